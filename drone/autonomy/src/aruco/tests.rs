//! The detector end to end on rendered images with known truth.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::synth::{Placed, add_noise, blur, clutter, draw};
use super::*;

/// Prints every marker of `dict` on a white sheet, `cell_px` per cell, turned by `turns` quarter
/// turns clockwise; returns the image and, per id, where its top-left corner must be found.
fn sheet(dict: &Dictionary, cell_px: usize, turns: usize) -> (GrayImage, Vec<[f64; 2]>) {
    let n = dict.marker_size + 2;
    let tile = (n + 4) * cell_px;
    let per_row = (dict.len() as f64).sqrt().ceil() as usize;
    let rows = dict.len().div_ceil(per_row);
    let mut image = GrayImage::filled(per_row * tile + 2 * cell_px, rows * tile + 2 * cell_px, 230);
    let mut top_left = Vec::new();
    for id in 0..dict.len() {
        let (ox, oy) =
            (cell_px + (id % per_row) * tile + 2 * cell_px, cell_px + (id / per_row) * tile + 2 * cell_px);
        for r in 0..n {
            for c in 0..n {
                // Printed cell (r, c) lands at (r', c') after the turns.
                let (mut rr, mut cc) = (r, c);
                for _ in 0..turns {
                    (rr, cc) = (cc, n - 1 - rr);
                }
                let white = dict.printed_cell(id as u32, r, c) == Some(true);
                for y in 0..cell_px {
                    let row = (oy + rr * cell_px + y) * image.width + ox + cc * cell_px;
                    image.data[row..row + cell_px].fill(if white { 230 } else { 25 });
                }
            }
        }
        // The printed top-left corner of the black square after the turns.
        let side = (n * cell_px) as f64;
        let corner = match turns % 4 {
            0 => [0.0, 0.0],
            1 => [side, 0.0],
            2 => [side, side],
            _ => [0.0, side],
        };
        top_left.push([ox as f64 + corner[0] - 0.5, oy as f64 + corner[1] - 0.5]);
    }
    (image, top_left)
}

#[test]
fn every_marker_of_every_dictionary_decodes_in_every_rotation() {
    let families = [
        Predefined::Dict4x4_1000,
        Predefined::Dict5x5_1000,
        Predefined::Dict6x6_1000,
        Predefined::Dict7x7_1000,
        Predefined::ArucoOriginal,
        Predefined::AprilTag16h5,
        Predefined::AprilTag25h9,
        Predefined::AprilTag36h10,
        Predefined::AprilTag36h11,
        Predefined::ArucoMip36h12,
    ];
    for which in families {
        let dict = Dictionary::predefined(which);
        let mut detector = Detector::new(dict, DetectorParams::default());
        for turns in 0..4 {
            let (image, top_left) = sheet(dict, 4, turns);
            let mut found = detector.detect(&image);
            found.sort_by_key(|m| m.id);
            let ids: Vec<u32> = found.iter().map(|m| m.id).collect();
            let missing: Vec<u32> =
                (0..dict.len() as u32).filter(|id| ids.binary_search(id).is_err()).collect();
            assert!(missing.is_empty(), "{} turned {turns}: missing {missing:?}", dict.name);
            assert_eq!(found.len(), dict.len(), "{} turned {turns}: duplicates or extras", dict.name);
            for m in found.iter().filter(|m| {
                // A few markers of the original ArUco dictionary look the same turned: their corner
                // order is ambiguous for any detector.
                let code = dict.code(m.id).unwrap_or(0);
                !rotations(code, dict.marker_size)[1..].contains(&code)
            }) {
                let want = top_left[m.id as usize];
                let err = ((m.corners[0][0] - want[0]).powi(2) + (m.corners[0][1] - want[1]).powi(2)).sqrt();
                assert!(
                    err < 0.5,
                    "{} id {} turned {turns}: top-left at {:?}, want {want:?}",
                    dict.name,
                    m.id,
                    m.corners[0]
                );
            }
        }
    }
}

fn camera() -> CameraModel {
    CameraModel::pinhole(640, 480, 462.0, 462.0, 319.5, 239.5)
}

/// A marker facing the camera at `distance_m`, tilted `tilt_deg` about its vertical axis, turned
/// `roll_deg` in its plane, offset sideways by `offset` (fractions of the view).
fn facing(distance_m: f64, tilt_deg: f64, roll_deg: f64, offset: [f64; 2]) -> Isometry3<f64> {
    let flip = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let tilt = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), tilt_deg.to_radians());
    let roll = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll_deg.to_radians());
    let t = Translation3::new(offset[0] * distance_m * 0.6, offset[1] * distance_m * 0.45, distance_m);
    Isometry3::from_parts(t, flip * tilt * roll)
}

struct Case {
    distance_m: f64,
    tilt_deg: f64,
    blur_px: f64,
    noise: f64,
}

#[test]
fn markers_are_found_with_accurate_corners_and_poses() {
    let dict = Dictionary::predefined(Predefined::Dict4x4_50);
    let cam = camera();
    let mut detector = Detector::new(dict, DetectorParams::default());
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut corner_errors = Vec::new();
    let cases = [
        Case { distance_m: 0.6, tilt_deg: 0.0, blur_px: 0.0, noise: 0.0 },
        Case { distance_m: 1.5, tilt_deg: 30.0, blur_px: 0.0, noise: 3.0 },
        Case { distance_m: 2.0, tilt_deg: 50.0, blur_px: 0.8, noise: 3.0 },
        Case { distance_m: 3.0, tilt_deg: 20.0, blur_px: 1.0, noise: 5.0 },
        Case { distance_m: 4.0, tilt_deg: 10.0, blur_px: 0.5, noise: 2.0 },
    ];
    for (k, case) in cases.iter().enumerate() {
        for roll in [0.0, 37.0, 190.0] {
            let mut image = clutter(640, 480, &mut rng, 12);
            let id = rng.random_range(0..50);
            let marker = Placed {
                dictionary: dict,
                id: Some(id),
                decoy_bits: 0,
                camera_from_marker: facing(case.distance_m, case.tilt_deg, roll, [0.2, -0.1]),
                side_m: 0.2,
                margin_cells: 1.0,
                levels: [30, 220],
            };
            draw(&mut image, &cam, &marker, 4);
            blur(&mut image, case.blur_px);
            add_noise(&mut image, case.noise, &mut rng);
            let found = detector.detect(&image);
            assert_eq!(found.len(), 1, "case {k} roll {roll}: {found:?}");
            assert_eq!(found[0].id, id);
            let truth = marker.corners(&cam).unwrap();
            for (c, t) in found[0].corners.iter().zip(&truth) {
                corner_errors.push(((c[0] - t[0]).powi(2) + (c[1] - t[1]).powi(2)).sqrt());
            }
            let pose = estimate_pose(&cam, &found[0].corners, 0.2).unwrap();
            let dt = (pose.camera_from_marker.translation.vector
                - marker.camera_from_marker.translation.vector)
                .norm();
            let dr =
                pose.camera_from_marker.rotation.angle_to(&marker.camera_from_marker.rotation).to_degrees();
            assert!(dt < 0.02 * case.distance_m, "case {k} roll {roll}: translation off by {dt} m");
            assert!(dr < 5.0, "case {k} roll {roll}: rotation off by {dr} deg");
        }
    }
    corner_errors.sort_by(f64::total_cmp);
    let median = corner_errors[corner_errors.len() / 2];
    let worst = corner_errors[corner_errors.len() - 1];
    assert!(median < 0.25 && worst < 1.0, "corner error median {median} px, worst {worst} px");
}

#[test]
fn clutter_decoys_and_noise_give_no_markers() {
    let dict = Dictionary::predefined(Predefined::Dict4x4_50);
    let cam = camera();
    let mut detector = Detector::new(dict, DetectorParams::default());
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for k in 0..12 {
        let mut image = clutter(640, 480, &mut rng, 40);
        // Decoys: black-framed squares whose cells are no marker of the dictionary in any rotation,
        // and markers of another dictionary.
        for d in 0..3 {
            let bits = loop {
                let b: u64 = rng.random_range(0..1 << 16);
                if dict.distance(b) > 1 {
                    break b;
                }
            };
            let decoy = Placed {
                dictionary: dict,
                id: None,
                decoy_bits: bits,
                camera_from_marker: facing(
                    1.0 + d as f64,
                    15.0 * d as f64,
                    10.0,
                    [-0.4 + 0.4 * d as f64, 0.2],
                ),
                side_m: 0.2,
                margin_cells: 1.0,
                levels: [30, 220],
            };
            draw(&mut image, &cam, &decoy, 2);
        }
        let other = Placed {
            dictionary: Dictionary::predefined(Predefined::Dict6x6_250),
            id: Some(k),
            decoy_bits: 0,
            camera_from_marker: facing(1.2, 0.0, 0.0, [0.0, -0.5]),
            side_m: 0.2,
            margin_cells: 1.0,
            levels: [30, 220],
        };
        draw(&mut image, &cam, &other, 2);
        blur(&mut image, 0.6);
        add_noise(&mut image, 4.0, &mut rng);
        assert_eq!(detector.detect(&image), Vec::<Marker>::new(), "image {k}");
    }
    // Pure noise.
    let mut noise = GrayImage::filled(640, 480, 128);
    add_noise(&mut noise, 60.0, &mut rng);
    assert!(detector.detect(&noise).is_empty());
}

#[test]
fn any_image_is_handled_without_panic() {
    let dict = Dictionary::predefined(Predefined::Dict4x4_50);
    let mut detector = Detector::new(dict, DetectorParams::default());
    for (w, h) in [(0, 0), (1, 1), (3, 7), (8, 8), (9, 600), (641, 3), (1001, 999)] {
        for level in [0u8, 255] {
            assert!(detector.detect(&GrayImage::filled(w, h, level)).is_empty(), "{w}x{h}");
        }
    }
    // A truncated buffer is no image.
    assert!(detector.detect(&GrayImage { width: 100, height: 100, data: vec![0; 10] }).is_empty());
    // A marker filling nearly the whole image, and one cut by the image border.
    let cam = camera();
    for (distance, offset) in [(0.16, [0.0, 0.0]), (0.8, [0.95, 0.0])] {
        let mut image = GrayImage::filled(640, 480, 128);
        let m = Placed {
            dictionary: dict,
            id: Some(3),
            decoy_bits: 0,
            camera_from_marker: facing(distance, 0.0, 0.0, offset),
            side_m: 0.2,
            margin_cells: 1.0,
            levels: [30, 220],
        };
        draw(&mut image, &cam, &m, 1);
        let found = detector.detect(&image);
        assert!(found.len() <= 1 && found.iter().all(|f| f.id == 3), "{found:?}");
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
    /// The fuzz target's property (`uav_fuzz::detect_markers`) on every run:
    /// any pixels give markers with finite corners, never a panic.
    #[test]
    fn arbitrary_pixels_never_panic(w in 1usize..80, h in 1usize..80, seed in 0u64..1000, blocky in proptest::bool::ANY) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let data: Vec<u8> = if blocky {
            // Large flat patches make many quadrilateral candidates.
            (0..w * h).map(|i| if (i % w / 7 + i / w / 7) % 2 == 0 { 20 } else { rng.random_range(0..=255) }).collect()
        } else {
            (0..w * h).map(|_| rng.random()).collect()
        };
        let image = GrayImage { width: w, height: h, data };
        let mut detector = Detector::new(Dictionary::predefined(Predefined::Dict4x4_50), DetectorParams::default());
        for m in detector.detect(&image) {
            proptest::prop_assert!(m.corners.iter().flatten().all(|v| v.is_finite()));
        }
    }
}
