//! Encode + decode cost of the hot messages: a pose (target < 1 µs) and a 640x480 RGB image
//! (target >= 2 GB/s).
#![allow(clippy::unwrap_used, missing_docs)] // Benchmark code: fixed inputs; criterion macros make undocumented items.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use uav_wire::codec::{decode, encode_into};
use uav_wire::msg::{Header, Image, Point, Pose, PoseStamped, Quaternion};

fn pose() -> PoseStamped {
    PoseStamped {
        header: Header::new(123_456_789, "world"),
        pose: Pose {
            position: Point { x: 1.0, y: 2.0, z: 3.0 },
            orientation: Quaternion { x: 0.1, y: 0.2, z: 0.3, w: 0.9 },
        },
    }
}

fn image() -> Image {
    let (w, h) = (640u32, 480u32);
    Image {
        header: Header::new(1, "uav1/camera_optical"),
        height: h,
        width: w,
        encoding: "rgb8".into(),
        is_bigendian: 0,
        step: w * 3,
        data: (0..w * h * 3).map(|i| (i % 251) as u8).collect(),
    }
}

fn bench(c: &mut Criterion) {
    let mut buf = Vec::new();
    let p = pose();
    c.bench_function("pose encode+decode", |b| {
        b.iter(|| {
            encode_into(black_box(&p), &mut buf).unwrap();
            black_box(decode::<PoseStamped>(&buf).unwrap())
        });
    });
    let img = image();
    let mut group = c.benchmark_group("image 640x480 rgb8");
    group.throughput(Throughput::Bytes(img.data.len() as u64));
    group.bench_function("encode+decode", |b| {
        b.iter(|| {
            encode_into(black_box(&img), &mut buf).unwrap();
            black_box(decode::<Image>(&buf).unwrap())
        });
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
