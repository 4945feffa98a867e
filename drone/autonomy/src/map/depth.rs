//! Depth images to world points for the map: pinhole back-projection with the camera's intrinsics,
//! through `world_from_camera` (the body pose at the image stamp times the camera extrinsics).

use nalgebra::{Isometry3, Point3};

use crate::camera::CameraModel;

/// Which pixels become points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthFilter {
    /// Nearer readings are skipped (the sensor's minimum range), m.
    pub min_m: f64,
    /// Farther readings are skipped (beyond what the sensor measures reliably), m.
    pub max_m: f64,
    /// Every `stride`-th pixel along both axes (1 = all).
    pub stride: u32,
}

impl Default for DepthFilter {
    fn default() -> Self {
        Self { min_m: 0.3, max_m: 10.0, stride: 1 }
    }
}

/// Depth pixels as the camera delivers them.
#[derive(Debug, Clone, Copy)]
pub enum DepthPixels<'a> {
    /// `16UC1`: millimetres, little-endian, 0 = no reading.
    Millimetres(&'a [u8]),
    /// `32FC1`: metres, little-endian, NaN or 0 = no reading.
    Metres(&'a [u8]),
}

/// Why a depth image gives no points.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DepthError {
    /// Buffer size does not match the intrinsics and encoding.
    #[error("depth image holds {got} bytes, {width}x{height} needs {need}")]
    Size {
        /// Bytes present.
        got: usize,
        /// Bytes needed.
        need: usize,
        /// Width, px.
        width: u32,
        /// Height, px.
        height: u32,
    },
    /// An encoding other than 16UC1 / 32FC1.
    #[error("depth encoding {0:?} is not 16UC1 or 32FC1")]
    Encoding(String),
    /// Intrinsics that project nothing.
    #[error("depth intrinsics have a zero or non-finite focal length")]
    Intrinsics,
}

impl<'a> DepthPixels<'a> {
    /// The pixels of an image with ROS encoding `encoding`.
    pub fn from_encoding(encoding: &str, data: &'a [u8]) -> Result<Self, DepthError> {
        match encoding {
            "16UC1" | "mono16" => Ok(Self::Millimetres(data)),
            "32FC1" => Ok(Self::Metres(data)),
            other => Err(DepthError::Encoding(other.to_string())),
        }
    }

    /// The reading of pixel `index` (row-major), m; `None` past the end, 0 or NaN where none.
    pub fn metres(&self, index: usize) -> Option<f64> {
        match self {
            Self::Millimetres(d) => {
                let b = d.get(2 * index..2 * index + 2)?;
                Some(f64::from(u16::from_le_bytes([b[0], b[1]])) / 1000.0)
            }
            Self::Metres(d) => {
                let b = d.get(4 * index..4 * index + 4)?;
                Some(f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])))
            }
        }
    }

    fn bytes_per_pixel(&self) -> usize {
        match self {
            Self::Millimetres(_) => 2,
            Self::Metres(_) => 4,
        }
    }

    fn data(&self) -> &'a [u8] {
        match self {
            Self::Millimetres(d) | Self::Metres(d) => d,
        }
    }
}

/// Back-projects the pixels (every `filter.stride`-th) into world points in `out` (cleared first),
/// row by row, NaN where the filter drops a pixel: an organized cloud, whose width this returns
/// (`OccupancyMap::insert_image`). Depth streams are rectified: `k`'s distortion is not applied.
pub fn world_points(
    pixels: DepthPixels<'_>,
    k: &CameraModel,
    world_from_camera: &Isometry3<f64>,
    filter: &DepthFilter,
    out: &mut Vec<Point3<f32>>,
) -> Result<usize, DepthError> {
    out.clear();
    let (w, h) = (k.width as usize, k.height as usize);
    let need = w * h * pixels.bytes_per_pixel();
    if pixels.data().len() != need {
        return Err(DepthError::Size { got: pixels.data().len(), need, width: k.width, height: k.height });
    }
    if !(k.fx.is_finite() && k.fy.is_finite() && k.fx != 0.0 && k.fy != 0.0) {
        return Err(DepthError::Intrinsics);
    }
    // Monomorphised per encoding, and each column's ray slope divided once per image, not per
    // pixel: the back-projection stays bit for bit the same.
    match pixels {
        DepthPixels::Millimetres(d) => back_project(
            |i| f64::from(u16::from_le_bytes([d[2 * i], d[2 * i + 1]])) / 1000.0,
            k,
            world_from_camera,
            filter,
            out,
        ),
        DepthPixels::Metres(d) => back_project(
            |i| f64::from(f32::from_le_bytes([d[4 * i], d[4 * i + 1], d[4 * i + 2], d[4 * i + 3]])),
            k,
            world_from_camera,
            filter,
            out,
        ),
    }
    Ok((k.width as usize).div_ceil(filter.stride.max(1) as usize))
}

/// The points of the pixels whose depth (`depth_m(index)`, m) the filter keeps.
#[inline]
fn back_project(
    depth_m: impl Fn(usize) -> f64,
    k: &CameraModel,
    world_from_camera: &Isometry3<f64>,
    filter: &DepthFilter,
    out: &mut Vec<Point3<f32>>,
) {
    let (w, h) = (k.width as usize, k.height as usize);
    let stride = filter.stride.max(1) as usize;
    let rot = world_from_camera.rotation.to_rotation_matrix().into_inner();
    let t = world_from_camera.translation.vector;
    let columns: Vec<(usize, f64)> = (0..w).step_by(stride).map(|u| (u, (u as f64 - k.cx) / k.fx)).collect();
    for v in (0..h).step_by(stride) {
        let y = (v as f64 - k.cy) / k.fy;
        for &(u, x) in &columns {
            let z = depth_m(v * w + u);
            // NaN fails both comparisons.
            if !(z >= filter.min_m && z <= filter.max_m) {
                out.push(Point3::new(f32::NAN, f32::NAN, f32::NAN));
                continue;
            }
            let p = rot * nalgebra::Vector3::new(x * z, y * z, z) + t;
            out.push(Point3::new(p.x as f32, p.y as f32, p.z as f32));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    #[test]
    fn the_centre_pixel_lands_on_the_optical_axis_in_the_world() {
        let k = CameraModel::pinhole(3, 3, 2.0, 2.0, 1.0, 1.0);
        let mut data = vec![0u8; 18];
        data[8..10].copy_from_slice(&2000u16.to_le_bytes()); // pixel (1, 1): 2 m
        data[0..2].copy_from_slice(&100u16.to_le_bytes()); // pixel (0, 0): 0.1 m, too near
        // Optical z along world x (a forward camera at 1 m height).
        let optical = UnitQuaternion::from_basis_unchecked(&[-Vector3::y(), -Vector3::z(), Vector3::x()]);
        let pose = Isometry3::from_parts(Translation3::new(0.0, 0.0, 1.0), optical);
        let mut out = Vec::new();
        let width =
            world_points(DepthPixels::Millimetres(&data), &k, &pose, &DepthFilter::default(), &mut out);
        assert_eq!(width, Ok(3));
        assert_eq!(out.len(), 9, "organized: one point per pixel");
        assert_eq!(out[4], Point3::new(2.0, 0.0, 1.0));
        assert_eq!(out.iter().filter(|p| p.x.is_nan()).count(), 8, "no reading, too near: NaN");
        assert!(matches!(
            world_points(DepthPixels::Millimetres(&data[1..]), &k, &pose, &DepthFilter::default(), &mut out),
            Err(DepthError::Size { .. })
        ));
        let f = [f32::NAN, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect::<Vec<_>>();
        world_points(DepthPixels::Metres(&f), &k, &pose, &DepthFilter::default(), &mut out).unwrap();
        assert_eq!(out.iter().filter(|p| !p.x.is_nan()).count(), 1, "NaN and zero skipped");
        let every_other = DepthFilter { stride: 2, ..DepthFilter::default() };
        assert_eq!(world_points(DepthPixels::Metres(&f), &k, &pose, &every_other, &mut out), Ok(2));
        assert_eq!(out.len(), 4, "pixels (0, 0), (2, 0), (0, 2), (2, 2)");
        assert!(DepthPixels::from_encoding("rgb8", &f).is_err());
    }
}
