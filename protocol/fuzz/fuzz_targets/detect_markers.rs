#![no_main]
//! Arbitrary bytes as a pixel buffer: the first four give the size and encoding, the rest the
//! pixels. Conversion is an image or an error, detection a list of markers, never a panic; every
//! marker's corners are finite and its pose, if any, has a finite reprojection error.

use libfuzzer_sys::fuzz_target;
use uav_autonomy::aruco::{CameraModel, Detector, DetectorParams, Dictionary, GrayImage, Predefined, estimate_pose};

fuzz_target!(|data: &[u8]| {
    if data.len() < 4 {
        return;
    }
    let (w, h) = (usize::from(data[0]) + 1, usize::from(data[1]) + 1);
    let encoding = ["mono8", "rgb8", "bgr8", "rgba8", "bgra8", "16UC1"][usize::from(data[2]) % 6];
    let which = [Predefined::Dict4x4_50, Predefined::AprilTag36h11][usize::from(data[3]) % 2];
    let channels = match encoding {
        "mono8" => 1,
        "rgb8" | "bgr8" => 3,
        _ => 4,
    };
    let Ok(image) = GrayImage::from_encoded(encoding, w, h, w * channels, &data[4..]) else { return };
    let mut detector = Detector::new(Dictionary::predefined(which), DetectorParams::default());
    let camera = CameraModel::pinhole(w as u32, h as u32, 300.0, 300.0, w as f64 / 2.0, h as f64 / 2.0);
    for m in detector.detect(&image) {
        assert!(m.corners.iter().flatten().all(|v| v.is_finite()));
        if let Some(pose) = estimate_pose(&camera, &m.corners, 0.2) {
            assert!(pose.reprojection_error_px.is_finite());
        }
    }
});
