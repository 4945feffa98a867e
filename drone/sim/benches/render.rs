//! Camera rendering throughput in the plant world on one core: RGB 640x480 and depth 424x240 frames
//! per second. Missions sped up 20x need 30 x 20 = 600 RGB and 15 x 20 = 300 depth frames/s.
#![allow(missing_docs)] // criterion macros make undocumented items.

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use uav_autonomy::aruco::{Dictionary, Predefined};
use uav_autonomy::world::World;
use uav_protocol::config::source_config_dir;
use uav_protocol::msg::Header;
use uav_sim::camera::{ColourModel, DepthModel, Pinhole, Scene, forward_camera, render, render_depth};

fn render_bench(c: &mut Criterion) {
    let world = World::load(&source_config_dir().expect("config dir").join("worlds/plant_20x10.json"))
        .expect("plant");
    let scene = Scene::new(&world, Dictionary::predefined(Predefined::Dict4x4_50));
    // Looking along the plant's aisle from its first exploration point: tanks, walls and a marker.
    let body = Isometry3::from_parts(
        Translation3::new(4.0, 4.5, 1.5),
        UnitQuaternion::from_euler_angles(0.0, 0.0, 1.3),
    );
    let pose = body * forward_camera(Vector3::new(0.1, 0.0, 0.0), 0.0);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let rgb = Pinhole::from_hfov(640, 480, 69.0);
    let depth = Pinhole::from_hfov(424, 240, 87.0);
    let header = Header::default();
    c.bench_function("render_rgb_640x480_plant", |b| {
        b.iter(|| {
            black_box(render(&scene, &rgb, &pose, &ColourModel { noise: 3.0, blur_px: 0 }, &mut rng, &header))
        });
    });
    c.bench_function("render_depth_424x240_plant", |b| {
        b.iter(|| black_box(render_depth(&scene, &depth, &pose, &DepthModel::default(), &mut rng, &header)));
    });
}

criterion_group!(benches, render_bench);
criterion_main!(benches);
