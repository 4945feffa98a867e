//! `aruco-bench`: generates the marker benchmark set (rendered with exact truth, hard cases
//! included), runs our detector and pose on it, and writes both for `scripts/aruco_bench.py`,
//! which runs OpenCV's `ArucoDetector` on the same files and prints the comparison.
//!
//! Usage: `cargo run --release -p uav-e2e --bin aruco-bench -- [--images 300] [--seed 1]
//! [--dir out/aruco-bench]` (or `scripts/aruco-bench.sh`, which runs both).
//!
//! Set: 640x480 grey frames from a 69° camera (the D435's colour stream), DICT_4X4_50 markers of
//! 0.1-0.2 m on cluttered backgrounds, in categories: `easy` (0.5-2.5 m, tilt below 30°, clean),
//! `far` (4-6 m: 8-23 px), `tilt` (60-80°), `blur` (sigma 1.5-3 px), `noise` (sigma 10-25),
//! `dark` (8-20% light), `occluded` (a square over part of the marker), plus decoys in most frames
//! (black-framed squares whose cells are no marker, markers of DICT_6X6_250) and frames with only
//! decoys.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use uav_autonomy::aruco::synth::{Placed, add_noise, blur, clutter, draw, scale};
use uav_autonomy::aruco::{
    CameraModel, Detector, DetectorParams, Dictionary, GrayImage, Predefined, estimate_pose,
};
use uav_drone::image_io;
use uav_protocol::clock::Stopwatch;

/// Printed for `--help` and with an unknown flag.
const USAGE: &str = "usage: aruco-bench [--images N] [--seed S] [--dir DIR] [--repeat K [--only CATEGORY]] [--windows MIN,MAX,STEP]";

const CATEGORIES: [&str; 8] = ["easy", "far", "tilt", "blur", "noise", "dark", "occluded", "negative"];

struct Args {
    images: usize,
    seed: u64,
    dir: PathBuf,
    /// Timed passes over the set (more for profiling); the figures are the last pass's.
    repeat: usize,
    /// The extra passes only over this category's frames (to profile one kind of image).
    only: Option<String>,
    /// Threshold windows (min, max, step), OpenCV's by default.
    windows: Option<[usize; 3]>,
}

fn args() -> anyhow::Result<Args> {
    let mut a = Args {
        images: 320,
        seed: 1,
        dir: PathBuf::from("out/aruco-bench"),
        repeat: 1,
        only: None,
        windows: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().with_context(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--images" => a.images = value()?.parse().context("--images")?,
            "--seed" => a.seed = value()?.parse().context("--seed")?,
            "--dir" => a.dir = value()?.into(),
            "--repeat" => a.repeat = value()?.parse().context("--repeat")?,
            "--only" => {
                let category = value()?;
                anyhow::ensure!(
                    CATEGORIES.contains(&category.as_str()),
                    "--only takes one of {CATEGORIES:?}"
                );
                a.only = Some(category);
            }
            "--windows" => {
                let v: Vec<usize> =
                    value()?.split(',').map(str::parse).collect::<Result<_, _>>().context("--windows")?;
                a.windows = Some(v.try_into().map_err(|_| anyhow::anyhow!("--windows takes MIN,MAX,STEP"))?);
            }
            other => return Err(uav_e2e::bench_args::not_a_flag(other, USAGE)),
        }
    }
    Ok(a)
}

fn camera() -> CameraModel {
    let fx = 640.0 / 2.0 / (69f64.to_radians() / 2.0).tan();
    CameraModel::pinhole(640, 480, fx, fx, 319.5, 239.5)
}

/// A marker pose: `distance_m` along a ray through a random point of the view, facing the camera,
/// tilted `tilt_deg` about a random in-plane axis, turned at random in its plane.
fn random_pose(rng: &mut ChaCha8Rng, distance_m: f64, tilt_deg: f64) -> Isometry3<f64> {
    let (x, y) = (rng.random_range(-0.45..0.45), rng.random_range(-0.32..0.32));
    let ray = Vector3::new(x, y, 1.0).normalize();
    let flip = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let axis_angle: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let axis = Unit::new_normalize(Vector3::new(axis_angle.cos(), axis_angle.sin(), 0.0));
    let tilt = UnitQuaternion::from_axis_angle(&axis, tilt_deg.to_radians());
    let roll =
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rng.random_range(0.0..std::f64::consts::TAU));
    Isometry3::from_parts(Translation3::from(ray * distance_m), flip * tilt * roll)
}

/// A code that is no marker of `dict` within one bit in any rotation.
fn decoy_bits(dict: &Dictionary, rng: &mut ChaCha8Rng) -> u64 {
    loop {
        let b = rng.random_range(0..1u64 << (dict.marker_size * dict.marker_size));
        if dict.distance(b) > 1 {
            return b;
        }
    }
}

struct Truth {
    id: u32,
    corners: [[f64; 2]; 4],
    pose: Isometry3<f64>,
    side_m: f64,
}

fn overlaps(boxes: &[[f64; 4]], b: [f64; 4]) -> bool {
    boxes.iter().any(|o| b[0] < o[2] && o[0] < b[2] && b[1] < o[3] && o[1] < b[3])
}

fn bbox(corners: &[[f64; 2]; 4], pad: f64) -> [f64; 4] {
    let xs = corners.map(|c| c[0]);
    let ys = corners.map(|c| c[1]);
    let min = |v: [f64; 4]| v.iter().copied().fold(f64::INFINITY, f64::min);
    let max = |v: [f64; 4]| v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    [min(xs) - pad, min(ys) - pad, max(xs) + pad, max(ys) + pad]
}

/// One frame of `category`: the image and its markers.
fn frame(category: &str, rng: &mut ChaCha8Rng, cam: &CameraModel) -> (GrayImage, Vec<Truth>) {
    let dict = Dictionary::predefined(Predefined::Dict4x4_50);
    let rectangles = rng.random_range(10..40);
    let mut image = clutter(640, 480, rng, rectangles);
    let mut truth = Vec::new();
    let mut boxes: Vec<[f64; 4]> = Vec::new();
    let wanted = if category == "negative" { 0 } else { rng.random_range(1..=3) };
    let mut ids: Vec<u32> = (0..50).collect();
    let mut attempts = 0;
    while truth.len() < wanted && attempts < 200 {
        attempts += 1;
        let side_m = if category == "far" { rng.random_range(0.1..0.2) } else { 0.2 };
        let (distance, tilt) = match category {
            "far" => (rng.random_range(4.0..6.0), rng.random_range(0.0..30.0)),
            "tilt" => (rng.random_range(0.8..3.0), rng.random_range(60.0..80.0)),
            _ => (rng.random_range(0.5..2.5), rng.random_range(0.0..30.0)),
        };
        let pick = rng.random_range(0..ids.len());
        let id = ids.swap_remove(pick);
        let marker = Placed {
            dictionary: dict,
            id: Some(id),
            decoy_bits: 0,
            camera_from_marker: random_pose(rng, distance, tilt),
            side_m,
            margin_cells: 1.0,
            levels: [rng.random_range(15..50), rng.random_range(190..245)],
        };
        let Some(corners) = marker.corners(cam) else { continue };
        let b = bbox(&corners, 0.3 * (corners[0][0] - corners[2][0]).abs().max(4.0));
        if b[0] < 4.0 || b[1] < 4.0 || b[2] > 635.0 || b[3] > 475.0 || overlaps(&boxes, b) {
            ids.push(id);
            continue;
        }
        boxes.push(b);
        draw(&mut image, cam, &marker, 4);
        truth.push(Truth { id, corners, pose: marker.camera_from_marker, side_m });
    }
    // Decoys: in the negatives always, elsewhere half the time.
    let decoys = if category == "negative" { rng.random_range(2..=4) } else { rng.random_range(0..=2) };
    for k in 0..decoys {
        let other = Dictionary::predefined(Predefined::Dict6x6_250);
        let (dictionary, id, bits) = if k % 2 == 0 {
            (dict, None, decoy_bits(dict, rng))
        } else {
            (other, Some(rng.random_range(0..250)), 0)
        };
        let decoy = Placed {
            dictionary,
            id,
            decoy_bits: bits,
            camera_from_marker: {
                let (distance, tilt) = (rng.random_range(0.8..2.5), rng.random_range(0.0..40.0));
                random_pose(rng, distance, tilt)
            },
            side_m: 0.2,
            margin_cells: 1.0,
            levels: [30, 220],
        };
        let Some(corners) = decoy.corners(cam) else { continue };
        let b = bbox(&corners, 6.0);
        if !overlaps(&boxes, b) {
            boxes.push(b);
            draw(&mut image, cam, &decoy, 2);
        }
    }
    if category == "occluded" {
        // A square over part of each marker: over the middle of a side (its border broken) or
        // over data cells near the centre.
        for t in &truth {
            let (a, b) = (t.corners[0], t.corners[1]);
            let centre = [
                t.corners.iter().map(|c| c[0]).sum::<f64>() / 4.0,
                t.corners.iter().map(|c| c[1]).sum::<f64>() / 4.0,
            ];
            let edge = [f64::midpoint(a[0], b[0]), f64::midpoint(a[1], b[1])];
            let w = rng.random_range(0.0..0.6);
            let c = [edge[0] * (1.0 - w) + centre[0] * w, edge[1] * (1.0 - w) + centre[1] * w];
            let r = rng.random_range(0.1..0.25) * ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
            let level = rng.random_range(60..160u8);
            for y in (c[1] - r).max(0.0) as usize..((c[1] + r) as usize).min(479) {
                for x in (c[0] - r).max(0.0) as usize..((c[0] + r) as usize).min(639) {
                    image.data[y * 640 + x] = level;
                }
            }
        }
    }
    match category {
        "blur" => blur(&mut image, rng.random_range(1.5..3.0)),
        "noise" => {
            let sigma = rng.random_range(10.0..25.0);
            add_noise(&mut image, sigma, rng);
        }
        "dark" => {
            scale(&mut image, rng.random_range(0.08..0.2));
            let sigma = rng.random_range(2.0..4.0);
            add_noise(&mut image, sigma, rng);
        }
        _ => {
            blur(&mut image, 0.5);
            add_noise(&mut image, 2.0, rng);
        }
    }
    (image, truth)
}

fn json_corners(c: &[[f64; 2]; 4]) -> String {
    let items: Vec<String> = c.iter().map(|p| format!("[{:.4},{:.4}]", p[0], p[1])).collect();
    format!("[{}]", items.join(","))
}

fn json_pose(p: &Isometry3<f64>) -> String {
    let r = p.rotation.scaled_axis();
    let t = p.translation.vector;
    format!("\"rvec\":[{:.8},{:.8},{:.8}],\"tvec\":[{:.8},{:.8},{:.8}]", r.x, r.y, r.z, t.x, t.y, t.z)
}

fn main() -> anyhow::Result<()> {
    let args = args()?;
    std::fs::create_dir_all(&args.dir).with_context(|| format!("{}: cannot create", args.dir.display()))?;
    let cam = camera();
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
    let mut truth_json = String::new();
    let mut files = Vec::new();
    for i in 0..args.images {
        let category = CATEGORIES[i % CATEGORIES.len()];
        let (image, truth) = frame(category, &mut rng, &cam);
        let name = format!("{i:04}_{category}.png");
        image_io::write_gray(&args.dir.join(&name), &image)?;
        let markers: Vec<String> = truth
            .iter()
            .map(|t| {
                format!(
                    "{{\"id\":{},\"side_m\":{},\"corners\":{},{}}}",
                    t.id,
                    t.side_m,
                    json_corners(&t.corners),
                    json_pose(&t.pose)
                )
            })
            .collect();
        writeln!(
            truth_json,
            "{{\"file\":\"{name}\",\"category\":\"{category}\",\"markers\":[{}]}}",
            markers.join(",")
        )?;
        files.push((name, truth));
    }
    let camera_json = format!(
        "{{\"width\":640,\"height\":480,\"fx\":{},\"fy\":{},\"cx\":{},\"cy\":{},\"dictionary\":\"DICT_4X4_50\"}}\n",
        cam.fx, cam.fy, cam.cx, cam.cy
    );
    std::fs::write(args.dir.join("camera.json"), camera_json)?;
    std::fs::write(args.dir.join("truth.jsonl"), truth_json)?;

    // Ours: read back from the files, as OpenCV will.
    let mut params = DetectorParams::default();
    if let Some([min, max, step]) = args.windows {
        params.adaptive_thresh_win_size_min = min;
        params.adaptive_thresh_win_size_max = max;
        params.adaptive_thresh_win_size_step = step;
    }
    let mut detector = Detector::new(Dictionary::predefined(Predefined::Dict4x4_50), params);
    let images: Vec<GrayImage> = files
        .iter()
        .map(|(name, _)| image_io::read_gray(&args.dir.join(name)))
        .collect::<anyhow::Result<_>>()?;
    // One warm-up pass, then the timed one.
    for image in images.iter().take(8) {
        detector.detect(image);
    }
    let mut ours = String::new();
    let mut times = Vec::new();
    for _ in 1..args.repeat {
        for ((name, _), image) in files.iter().zip(&images) {
            if args.only.as_ref().is_none_or(|c| name.ends_with(&format!("_{c}.png"))) {
                detector.detect(image);
            }
        }
    }
    for ((name, truth), image) in files.iter().zip(&images) {
        let watch = Stopwatch::start();
        let found = detector.detect(image);
        let poses: Vec<_> = found
            .iter()
            .map(|m| {
                let side = truth.iter().find(|t| t.id == m.id).map_or(0.2, |t| t.side_m);
                (m, side, estimate_pose(&cam, &m.corners, side))
            })
            .collect();
        let ms = watch.elapsed_ms();
        times.push(ms);
        let markers: Vec<String> = poses
            .iter()
            .map(|(m, _, pose)| {
                let pose_json = pose
                    .as_ref()
                    .map_or_else(String::new, |p| format!(",{}", json_pose(&p.camera_from_marker)));
                format!("{{\"id\":{},\"corners\":{}{pose_json}}}", m.id, json_corners(&m.corners))
            })
            .collect();
        writeln!(ours, "{{\"file\":\"{name}\",\"time_ms\":{ms:.4},\"markers\":[{}]}}", markers.join(","))?;
    }
    std::fs::write(args.dir.join("ours.jsonl"), ours)?;
    times.sort_by(f64::total_cmp);
    let mean = times.iter().sum::<f64>() / times.len().max(1) as f64;
    println!(
        "aruco-bench: {} frames in {}; ours (detection + pose): mean {mean:.2} ms, median {:.2} ms per frame",
        times.len(),
        args.dir.display(),
        times.get(times.len() / 2).copied().unwrap_or(f64::NAN)
    );
    Ok(())
}
