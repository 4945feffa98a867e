//! The pinhole camera with OpenCV's plumb-bob (Brown-Conrady) distortion, pixel centres at
//! integers: what `sensor_msgs/CameraInfo` and the ROS/OpenCV calibration files describe. One model
//! for every camera: the marker detector's colour camera and the map's depth camera.

use nalgebra::Point3;

/// Intrinsics and distortion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraModel {
    /// Image width, px.
    pub width: u32,
    /// Image height, px.
    pub height: u32,
    /// Focal length x, px.
    pub fx: f64,
    /// Focal length y, px.
    pub fy: f64,
    /// Principal point x, px.
    pub cx: f64,
    /// Principal point y, px.
    pub cy: f64,
    /// k1, k2, p1, p2, k3 (zeros: no distortion).
    pub distortion: [f64; 5],
}

/// Why the values do not make a camera.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum CameraError {
    /// An intrinsic or distortion coefficient is NaN or infinite.
    #[error("camera intrinsics or distortion are not finite")]
    NotFinite,
    /// A focal length is not positive.
    #[error("focal lengths must be positive, got fx {fx} fy {fy}")]
    FocalLength {
        /// fx, px.
        fx: f64,
        /// fy, px.
        fy: f64,
    },
}

impl CameraModel {
    /// A distortion-free camera.
    pub fn pinhole(width: u32, height: u32, fx: f64, fy: f64, cx: f64, cy: f64) -> Self {
        Self { width, height, fx, fy, cx, cy, distortion: [0.0; 5] }
    }

    /// Checks the values make a camera.
    pub fn validate(&self) -> Result<(), CameraError> {
        let finite =
            [self.fx, self.fy, self.cx, self.cy].iter().chain(&self.distortion).all(|v| v.is_finite());
        if !finite {
            return Err(CameraError::NotFinite);
        }
        if self.fx <= 0.0 || self.fy <= 0.0 {
            return Err(CameraError::FocalLength { fx: self.fx, fy: self.fy });
        }
        Ok(())
    }

    fn has_distortion(&self) -> bool {
        self.distortion.iter().any(|&k| k != 0.0)
    }

    /// Applies the distortion to normalized image coordinates.
    pub fn distort(&self, x: f64, y: f64) -> [f64; 2] {
        let [k1, k2, p1, p2, k3] = self.distortion;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        [
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        ]
    }

    /// The pixel a camera-frame point projects to; `None` behind the camera.
    pub fn project(&self, p: &Point3<f64>) -> Option<[f64; 2]> {
        if p.z <= 1e-9 {
            return None;
        }
        let [x, y] = self.distort(p.x / p.z, p.y / p.z);
        Some([self.fx * x + self.cx, self.fy * y + self.cy])
    }

    /// Normalized, undistorted coordinates of a pixel (the iterative inverse OpenCV's
    /// `undistortPoints` uses, run to convergence).
    pub fn undistort(&self, pixel: [f64; 2]) -> [f64; 2] {
        let xd = (pixel[0] - self.cx) / self.fx;
        let yd = (pixel[1] - self.cy) / self.fy;
        if !self.has_distortion() {
            return [xd, yd];
        }
        let (mut x, mut y) = (xd, yd);
        for _ in 0..50 {
            let [dx, dy] = self.distort(x, y);
            let (ex, ey) = (dx - xd, dy - yd);
            x -= ex;
            y -= ey;
            if ex.abs().max(ey.abs()) < 1e-12 {
                break;
            }
        }
        [x, y]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn undistortion_inverts_projection() {
        let mut cam = CameraModel::pinhole(640, 480, 600.0, 610.0, 320.5, 239.5);
        cam.distortion = [-0.28, 0.09, 0.001, -0.0005, -0.01];
        for p in [Point3::new(0.3, -0.2, 1.0), Point3::new(-0.5, 0.35, 1.2), Point3::new(0.0, 0.0, 3.0)] {
            let px = cam.project(&p).unwrap();
            let n = cam.undistort(px);
            assert!((n[0] - p.x / p.z).abs() < 1e-9 && (n[1] - p.y / p.z).abs() < 1e-9, "{n:?}");
        }
        assert!(cam.project(&Point3::new(0.0, 0.0, -1.0)).is_none());
        assert!(cam.validate().is_ok());
        cam.fx = 0.0;
        assert!(cam.validate().is_err());
    }
}
