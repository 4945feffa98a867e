//! `uav-drone detect`: markers in image files, one JSON line per image, with OpenCV's conventions
//! (corners TL, TR, BR, BL in pixels; Rodrigues `rvec` and `tvec` in metres of the marker in the
//! camera frame), for debugging cameras and markers.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use serde::Deserialize;
use serde_json::json;
use uav_autonomy::aruco::{
    CameraModel, Detector, DetectorParams, Dictionary, GrayImage, Marker, Predefined, estimate_pose,
};
use uav_protocol::clock::Stopwatch;

use crate::image_io;

/// Arguments of `uav-drone detect`.
#[derive(Debug, clap::Args)]
pub struct DetectArgs {
    /// Dictionary, by OpenCV name with or without `DICT_` (4x4_50, 6x6_250, aruco_original, apriltag_36h11, ...).
    #[arg(long, default_value = "DICT_4X4_50")]
    pub dictionary: String,
    /// Camera calibration (ROS/OpenCV camera YAML: image_width, image_height, camera_matrix,
    /// distortion_model, distortion_coefficients). Without it no poses are computed.
    #[arg(long, value_name = "FILE")]
    pub camera: Option<PathBuf>,
    /// Printed side of the black square, m: `0.2` for every marker, `ID=SIZE` for one id; repeatable.
    #[arg(long = "marker-size", value_name = "SIZE|ID=SIZE")]
    pub marker_size: Vec<String>,
    /// Write each image with its detections drawn (PNG) into this folder.
    #[arg(long, value_name = "DIR")]
    pub annotate: Option<PathBuf>,
    /// Image files (PNG or JPEG).
    #[arg(required = true)]
    pub images: Vec<PathBuf>,
}

#[derive(Debug, Deserialize)]
struct YamlMatrix {
    rows: usize,
    cols: usize,
    data: Vec<f64>,
}

#[derive(Debug, Deserialize)]
struct CameraYaml {
    image_width: u32,
    image_height: u32,
    camera_matrix: YamlMatrix,
    #[serde(default)]
    distortion_model: Option<String>,
    #[serde(default)]
    distortion_coefficients: Option<YamlMatrix>,
}

/// Reads a ROS/OpenCV camera calibration YAML file.
pub fn read_camera_yaml(path: &Path) -> anyhow::Result<CameraModel> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
    parse_camera_yaml(&text).with_context(|| format!("{}", path.display()))
}

fn parse_camera_yaml(text: &str) -> anyhow::Result<CameraModel> {
    let y: CameraYaml = serde_yaml::from_str(text).context("not a camera calibration file")?;
    let k = &y.camera_matrix;
    if (k.rows, k.cols, k.data.len()) != (3, 3, 9) {
        bail!("camera_matrix must be 3x3 with 9 values, got {}x{} with {}", k.rows, k.cols, k.data.len());
    }
    let mut camera =
        CameraModel::pinhole(y.image_width, y.image_height, k.data[0], k.data[4], k.data[2], k.data[5]);
    let model = y.distortion_model.as_deref().unwrap_or("plumb_bob");
    let coefficients = y.distortion_coefficients.map(|d| d.data).unwrap_or_default();
    match model {
        "plumb_bob" | "radtan" | "" => {
            if coefficients.len() > 5 && coefficients[5..].iter().any(|&c| c != 0.0) {
                bail!(
                    "plumb_bob takes 5 distortion coefficients (k1 k2 p1 p2 k3), got {}",
                    coefficients.len()
                );
            }
            for (slot, value) in camera.distortion.iter_mut().zip(&coefficients) {
                *slot = *value;
            }
        }
        "none" => {}
        other => bail!("distortion model `{other}` is not supported (plumb_bob or none)"),
    }
    camera.validate()?;
    Ok(camera)
}

/// Marker sizes: one default and per-id overrides.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MarkerSizes {
    default_m: Option<f64>,
    by_id: BTreeMap<u32, f64>,
}

impl MarkerSizes {
    /// Parses `SIZE` and `ID=SIZE` items.
    pub fn parse(items: &[String]) -> anyhow::Result<Self> {
        let mut sizes = Self::default();
        for item in items {
            let size = |s: &str| -> anyhow::Result<f64> {
                let v: f64 =
                    s.parse().with_context(|| format!("--marker-size {item}: `{s}` is not a number"))?;
                if !(v.is_finite() && v > 0.0) {
                    bail!("--marker-size {item}: the size must be positive, in metres");
                }
                Ok(v)
            };
            match item.split_once('=') {
                Some((id, s)) => {
                    let id: u32 = id
                        .parse()
                        .with_context(|| format!("--marker-size {item}: `{id}` is not a marker id"))?;
                    sizes.by_id.insert(id, size(s)?);
                }
                None => sizes.default_m = Some(size(item)?),
            }
        }
        Ok(sizes)
    }

    /// The side of marker `id`, m.
    pub fn of(&self, id: u32) -> Option<f64> {
        self.by_id.get(&id).copied().or(self.default_m)
    }
}

/// The JSON line for one image.
fn report(
    file: &Path,
    markers: &[Marker],
    camera: Option<&CameraModel>,
    sizes: &MarkerSizes,
    ms: f64,
) -> serde_json::Value {
    let items: Vec<serde_json::Value> = markers
        .iter()
        .map(|m| {
            // Corners are f32 inside the detector: four decimals say all they know.
            let corners = m.corners.map(|c| c.map(|v| (v * 1e4).round() / 1e4));
            let mut item = json!({ "id": m.id, "corners": corners, "hamming": m.hamming });
            if let (Some(cam), Some(side)) = (camera, sizes.of(m.id))
                && let Some(pose) = estimate_pose(cam, &m.corners, side)
            {
                let r = pose.camera_from_marker.rotation.scaled_axis();
                let t = pose.camera_from_marker.translation.vector;
                item["rvec"] = json!([r.x, r.y, r.z]);
                item["tvec"] = json!([t.x, t.y, t.z]);
                item["reprojection_error_px"] = json!(pose.reprojection_error_px);
            }
            item
        })
        .collect();
    json!({ "file": file.display().to_string(), "markers": items, "time_ms": ms })
}

/// Runs the tool; returns the JSON lines, and fails at the end naming the images it could not read.
pub fn run(args: &DetectArgs, mut out: impl std::io::Write) -> anyhow::Result<()> {
    let which: Predefined = args.dictionary.parse().map_err(anyhow::Error::msg)?;
    let camera = args.camera.as_deref().map(read_camera_yaml).transpose()?;
    let sizes = MarkerSizes::parse(&args.marker_size)?;
    if camera.is_some() && sizes == MarkerSizes::default() {
        bail!("--camera needs --marker-size for the poses");
    }
    if let Some(dir) = &args.annotate {
        std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    }
    let mut detector = Detector::new(Dictionary::predefined(which), DetectorParams::default());
    let mut failed = Vec::new();
    for path in &args.images {
        let image = match image_io::read_gray(path) {
            Ok(image) => image,
            Err(e) => {
                eprintln!("error: {e:#}");
                failed.push(path.display().to_string());
                continue;
            }
        };
        if let Some(cam) = &camera
            && (cam.width as usize, cam.height as usize) != (image.width, image.height)
        {
            eprintln!(
                "warning: {}: image is {}x{} but the calibration is for {}x{}",
                path.display(),
                image.width,
                image.height,
                cam.width,
                cam.height
            );
        }
        let watch = Stopwatch::start();
        let markers = detector.detect(&image);
        let ms = watch.elapsed_ms();
        writeln!(out, "{}", report(path, &markers, camera.as_ref(), &sizes, ms))?;
        if let Some(dir) = &args.annotate {
            let name = path.file_stem().map_or_else(|| "image".into(), |s| s.to_string_lossy().into_owned());
            let (w, h, rgb) = annotate(&image, &markers);
            image_io::write_rgb(&dir.join(format!("{name}.png")), w, h, rgb)?;
        }
    }
    if !failed.is_empty() {
        bail!("{} of {} images could not be read: {}", failed.len(), args.images.len(), failed.join(", "));
    }
    Ok(())
}

/// 3x5 digits, one row per nibble (bit 2 = left column).
const DIGITS: [[u8; 5]; 10] = [
    [7, 5, 5, 5, 7],
    [2, 6, 2, 2, 7],
    [7, 1, 7, 4, 7],
    [7, 1, 7, 1, 7],
    [5, 5, 7, 1, 1],
    [7, 4, 7, 1, 7],
    [7, 4, 7, 5, 7],
    [7, 1, 1, 1, 1],
    [7, 5, 7, 5, 7],
    [7, 5, 7, 1, 7],
];

/// The grey image in colour with each marker's outline (green), its top-left corner (red) and its
/// id (yellow, at the centre).
pub fn annotate(image: &GrayImage, markers: &[Marker]) -> (usize, usize, Vec<u8>) {
    let (w, h) = (image.width, image.height);
    let mut rgb: Vec<u8> = image.data.iter().flat_map(|&g| [g, g, g]).collect();
    let mut put = |x: i64, y: i64, c: [u8; 3]| {
        if x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h {
            let i = (y as usize * w + x as usize) * 3;
            rgb[i..i + 3].copy_from_slice(&c);
        }
    };
    for m in markers {
        for k in 0..4 {
            let (a, b) = (m.corners[k], m.corners[(k + 1) % 4]);
            let steps = ((a[0] - b[0]).abs().max((a[1] - b[1]).abs()).ceil() as usize).max(1);
            for s in 0..=steps {
                let t = s as f64 / steps as f64;
                put(
                    (a[0] + t * (b[0] - a[0])).round() as i64,
                    (a[1] + t * (b[1] - a[1])).round() as i64,
                    [0, 255, 0],
                );
            }
        }
        let tl = m.corners[0];
        for dy in -2..=2 {
            for dx in -2..=2 {
                put(tl[0].round() as i64 + dx, tl[1].round() as i64 + dy, [255, 0, 0]);
            }
        }
        let text = m.id.to_string();
        let scale = 2i64;
        let cx =
            (m.corners.iter().map(|c| c[0]).sum::<f64>() / 4.0) as i64 - text.len() as i64 * 4 * scale / 2;
        let cy = (m.corners.iter().map(|c| c[1]).sum::<f64>() / 4.0) as i64 - 5 * scale / 2;
        for (n, digit) in text.bytes().enumerate() {
            let glyph = DIGITS[usize::from(digit - b'0')];
            for (row, bits) in glyph.iter().enumerate() {
                for col in 0..3 {
                    if bits >> (2 - col) & 1 == 1 {
                        for sy in 0..scale {
                            for sx in 0..scale {
                                put(
                                    cx + (n as i64 * 4 + col) * scale + sx,
                                    cy + row as i64 * scale + sy,
                                    [255, 230, 0],
                                );
                            }
                        }
                    }
                }
            }
        }
    }
    (w, h, rgb)
}

#[cfg(test)]
mod tests {
    use super::*;

    const ROS_YAML: &str = "image_width: 640\nimage_height: 480\ncamera_name: d435_color\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [615.1, 0.0, 320.5, 0.0, 615.3, 240.2, 0.0, 0.0, 1.0]\ndistortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0.1, -0.2, 0.001, 0.002, 0.0]\nrectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n";

    #[test]
    fn ros_camera_yaml_is_read_and_bad_ones_are_explained() {
        let cam = parse_camera_yaml(ROS_YAML).unwrap();
        assert_eq!((cam.width, cam.height, cam.fx, cam.cy), (640, 480, 615.1, 240.2));
        assert_eq!(cam.distortion, [0.1, -0.2, 0.001, 0.002, 0.0]);
        let fisheye = ROS_YAML.replace("plumb_bob", "equidistant");
        assert!(format!("{:#}", parse_camera_yaml(&fisheye).unwrap_err()).contains("equidistant"));
        let short =
            ROS_YAML.replace("data: [615.1, 0.0, 320.5, 0.0, 615.3, 240.2, 0.0, 0.0, 1.0]", "data: [1, 2]");
        assert!(format!("{:#}", parse_camera_yaml(&short).unwrap_err()).contains("3x3"));
        assert!(parse_camera_yaml("image_width: [").is_err());
    }

    #[test]
    fn marker_sizes_take_a_default_and_per_id_values() {
        let s = MarkerSizes::parse(&["0.2".into(), "7=0.15".into()]).unwrap();
        assert_eq!((s.of(7), s.of(3)), (Some(0.15), Some(0.2)));
        assert!(MarkerSizes::parse(&["x=0.1".into()]).is_err());
        assert!(MarkerSizes::parse(&["-1".into()]).is_err());
        assert_eq!(MarkerSizes::parse(&[]).unwrap().of(0), None);
    }
}
