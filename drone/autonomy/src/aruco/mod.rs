//! Square fiducial markers as OpenCV's ArUco module defines them: the predefined dictionaries,
//! a detector comparable with OpenCV's `ArucoDetector`, and marker poses.
//!
//! Pipeline (`detector.rs`): adaptive thresholds at several window sizes (`threshold.rs`), outer
//! borders by Suzuki-Abe border following (`contour.rs`), convex quadrilaterals (`quad.rs`), cells
//! sampled through the square-to-quad homography and matched in four rotations (`decode.rs`),
//! corners refined by edge fitting (`refine.rs`); the pose by IPPE plus Levenberg-Marquardt with
//! the full camera model (`pose.rs`, `crate::camera`). `synth.rs` renders markers with exact truth.

mod contour;
mod decode;
pub mod detector;
mod dictionary;
pub mod homography;
pub mod image;
pub mod pose;
mod quad;
mod refine;
pub mod synth;
mod threshold;

#[cfg(test)]
mod tests;

pub use crate::camera::CameraModel;
pub use decode::DecodeParams;
pub use detector::{Detector, DetectorParams, Marker};
pub use dictionary::{ALL, DataError, Dictionary, Predefined, rotations};
pub use image::{GrayImage, ImageError};
pub use pose::{MarkerPose, estimate as estimate_pose};
pub use quad::QuadFilter;
