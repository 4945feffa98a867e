//! RGB and depth cameras rendered from the world by a z-buffer rasterizer (`raster.rs`; tested
//! against plain ray casting): the floor, the hall's walls (the world bounds), the boxes, and the markers drawn from the real ArUco dictionary bits with their
//! white margin, at their true size and pose. Box faces are shaded (Lambert plus ambient) with a
//! procedural texture so images are not trivially clean; depth has noise growing with the square of
//! range and drops pixels at grazing angles and outside the sensor's range, like a RealSense D435.
//!
//! Frames: camera optical (x right, y down, z forward); the camera sits on the body through
//! `body_from_camera`. Marker frame as OpenCV's ArUco: x right, y up, z out of the face.

use nalgebra::{Isometry3, Point3, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use uav_autonomy::aruco::Dictionary;
use uav_autonomy::world::World;
use uav_protocol::msg::{CameraInfo, Header, Image, MarkerDetection, Pose};

mod raster;
mod shade;

use raster::{Face, NO_FACE};

/// A pinhole camera (no distortion: the D435's colour stream is close to it; the model field says
/// `plumb_bob` with zero coefficients, as its driver reports).
#[derive(Debug, Clone, PartialEq)]
pub struct Pinhole {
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
}

impl Pinhole {
    /// A camera of `width` x `height` with `hfov_deg` horizontal field of view, square pixels,
    /// centred principal point.
    pub fn from_hfov(width: u32, height: u32, hfov_deg: f64) -> Self {
        let fx = f64::from(width) / 2.0 / (hfov_deg.to_radians() / 2.0).tan();
        Self { width, height, fx, fy: fx, cx: f64::from(width) / 2.0, cy: f64::from(height) / 2.0 }
    }

    /// `sensor_msgs/CameraInfo` for this camera. ROS and OpenCV put pixel u's centre at coordinate u,
    /// where the renderer (pixel u spans [u, u + 1)) has it at u + 0.5: the published principal
    /// point is half a pixel less.
    pub fn info(&self, header: Header) -> CameraInfo {
        let (cx, cy) = (self.cx - 0.5, self.cy - 0.5);
        CameraInfo {
            header,
            height: self.height,
            width: self.width,
            k: [self.fx, 0.0, cx, 0.0, self.fy, cy, 0.0, 0.0, 1.0],
            p: [self.fx, 0.0, cx, 0.0, 0.0, self.fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
            ..CameraInfo::default()
        }
    }
}

pub use uav_autonomy::camera_mount::forward_camera;

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Surface {
    Floor,
    Wall,
    /// Index into the world's boxes.
    Box(usize),
}

/// A marker prepared for drawing: its frame and its printed cells.
#[derive(Debug, Clone)]
struct MarkerQuad {
    /// The scene face it is printed on.
    face: usize,
    world_from_marker: Isometry3<f64>,
    /// Side of the black square, m.
    side_m: f64,
    id: u32,
}

/// The world as the cameras see it.
#[derive(Debug, Clone)]
pub struct Scene {
    world: World,
    faces: Vec<Face>,
    markers: Vec<MarkerQuad>,
    dictionary: &'static Dictionary,
}

/// The scene's faces: the hall (floor, walls, ceiling at the bounds, seen from inside) and every
/// box's six faces (seen from outside).
fn faces(world: &World) -> Vec<Face> {
    let mut out = Vec::new();
    let (lo, hi) = (Vector3::from(world.bounds.min), Vector3::from(world.bounds.max));
    let centre = (lo + hi) / 2.0;
    let half = (hi - lo) / 2.0;
    let identity = nalgebra::Matrix3::identity();
    push_cuboid(&mut out, &centre, &identity, &half, -1.0, |axis, sign| {
        if axis == 2 && sign < 0.0 { Surface::Floor } else { Surface::Wall }
    });
    for (i, b) in world.boxes.iter().enumerate() {
        push_cuboid(
            &mut out,
            &Vector3::from(b.center),
            b.rotation().matrix(),
            &b.half_extents(),
            1.0,
            |_, _| Surface::Box(i),
        );
    }
    out
}

/// The six faces of a cuboid; `facing` 1 for outward normals (a box), -1 for inward (the hall).
fn push_cuboid(
    out: &mut Vec<Face>,
    centre: &Vector3<f64>,
    rotation: &nalgebra::Matrix3<f64>,
    half: &Vector3<f64>,
    facing: f64,
    surface: impl Fn(usize, f64) -> Surface,
) {
    for axis in 0..3 {
        let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
        for sign in [-1.0, 1.0] {
            let corner = |sa: f64, sb: f64| {
                let mut local = Vector3::zeros();
                local[axis] = sign * half[axis];
                local[a] = sa * half[a];
                local[b] = sb * half[b];
                Point3::from(centre + rotation * local)
            };
            let mut normal = Vector3::zeros();
            normal[axis] = sign * facing;
            out.push(Face {
                corners: vec![corner(-1.0, -1.0), corner(1.0, -1.0), corner(1.0, 1.0), corner(-1.0, 1.0)],
                normal: rotation * normal,
                surface: surface(axis, sign),
            });
        }
    }
}

pub use uav_autonomy::world::marker_frame;

impl Scene {
    /// The scene of `world` with markers from `dictionary`.
    pub fn new(world: &World, dictionary: &'static Dictionary) -> Self {
        let scene_faces = faces(world);
        let markers = world
            .markers
            .iter()
            .filter_map(|m| {
                let box_index = world.boxes.iter().position(|b| b.name == m.on_box)?;
                let normal = Vector3::from(m.normal).normalize();
                let face = scene_faces
                    .iter()
                    .position(|f| f.surface == Surface::Box(box_index) && f.normal.dot(&normal) > 0.99)?;
                Some(MarkerQuad {
                    face,
                    world_from_marker: marker_frame(Vector3::from(m.center), Vector3::from(m.normal)),
                    side_m: m.side_m,
                    id: m.id,
                })
            })
            .collect();
        Self { world: world.clone(), faces: scene_faces, markers, dictionary }
    }

    /// Follows a changed world (a box that appeared: the obstacle fault).
    pub fn set_world(&mut self, world: &World) {
        *self = Self::new(world, self.dictionary);
    }

    /// The markers fully visible in a rasterized frame: the centre and the four corners (pulled in by
    /// a tenth of the side) project into the image onto the marker's own face at the expected depth.
    fn visible_markers(
        &self,
        g: &raster::GBuffer,
        camera: &Pinhole,
        world_from_camera: &Isometry3<f64>,
    ) -> Vec<MarkerDetection> {
        let camera_from_world = world_from_camera.inverse();
        let project = |p: &Point3<f64>| {
            (p.z > 0.0).then(|| (camera.fx * p.x / p.z + camera.cx, camera.fy * p.y / p.z + camera.cy))
        };
        let mut out = Vec::new();
        'markers: for m in &self.markers {
            let camera_from_marker = camera_from_world * m.world_from_marker;
            // Facing the camera: the marker's z axis points towards it.
            if (camera_from_marker.rotation * Vector3::z()).dot(&camera_from_marker.translation.vector) >= 0.0
            {
                continue;
            }
            let half = m.side_m / 2.0;
            let corners = [(-half, half), (half, half), (half, -half), (-half, -half)];
            let mut corners_px = [0.0; 8];
            for (k, &(x, y)) in corners.iter().chain(&[(0.0, 0.0)]).enumerate() {
                let inset = if k < 4 { 0.9 } else { 1.0 };
                let p = camera_from_marker * Point3::new(x * inset, y * inset, 0.0);
                let Some((u, v)) = project(&p) else { continue 'markers };
                if u < 0.0 || v < 0.0 || u >= f64::from(camera.width) || v >= f64::from(camera.height) {
                    continue 'markers;
                }
                let i = v as usize * g.width + u as usize;
                if g.face[i] as usize != m.face || (g.z(i) - p.z).abs() > 0.02 + 0.01 * p.z {
                    continue 'markers;
                }
                if k < 4 {
                    let exact = project(&(camera_from_marker * Point3::new(x, y, 0.0)));
                    let (cu, cv) = exact.unwrap_or((u, v));
                    // In OpenCV's pixel convention, as the camera info (centres at integers).
                    corners_px[2 * k] = cu - 0.5;
                    corners_px[2 * k + 1] = cv - 0.5;
                }
            }
            out.push(MarkerDetection {
                marker_id: m.id,
                dictionary: self.dictionary.name.to_string(),
                side_m: m.side_m,
                corners_px,
                camera_from_marker: Pose::new(
                    camera_from_marker.translation.vector,
                    camera_from_marker.rotation,
                ),
                world_from_marker: Pose::new(
                    m.world_from_marker.translation.vector,
                    m.world_from_marker.rotation,
                ),
                reprojection_error_px: 0.0,
                covariance: [0.0; 36],
            });
        }
        out
    }
}

/// Depth sensor limits and noise.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthModel {
    /// Nearest valid depth, m.
    pub min_m: f64,
    /// Farthest valid depth, m.
    pub max_m: f64,
    /// Noise standard deviation per square metre of depth, 1/m (sigma = k * z²).
    pub noise_per_m: f64,
    /// Below this cosine between the ray and the surface normal the pixel is missing.
    pub grazing_cos: f64,
}

impl Default for DepthModel {
    fn default() -> Self {
        Self { min_m: 0.3, max_m: 8.0, noise_per_m: 0.002, grazing_cos: 0.12 }
    }
}

/// Pixel noise and blur of the colour camera.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ColourModel {
    /// Standard deviation of additive noise, grey levels.
    pub noise: f64,
    /// Box-blur radius, pixels (0 = sharp): defocus and motion blur, roughly.
    pub blur_px: u32,
}

/// A separable box blur of radius `r` over an interleaved 8-bit image with `channels` channels.
fn box_blur(data: &mut [u8], w: usize, h: usize, channels: usize, r: usize) {
    if r == 0 || w == 0 || h == 0 {
        return;
    }
    // Horizontal (lines are rows), then vertical (lines are columns), each a running sum clamped
    // at the borders.
    let mut tmp = vec![0u8; data.len()];
    blur_pass(data, &mut tmp, w, channels, h, w * channels, channels, r);
    blur_pass(&tmp, data, h, w * channels, w, channels, channels, r);
}

#[allow(clippy::too_many_arguments)]
fn blur_pass(
    src: &[u8],
    dst: &mut [u8],
    len: usize,
    stride: usize,
    lines: usize,
    line_stride: usize,
    channels: usize,
    r: usize,
) {
    let window = (2 * r + 1) as u32;
    for line in 0..lines {
        for c in 0..channels {
            let at = |k: usize| line * line_stride + k * stride + c;
            let sample = |k: isize| u32::from(src[at(k.clamp(0, len as isize - 1) as usize)]);
            let mut sum: u32 = (-(r as isize)..=r as isize).map(sample).sum();
            for k in 0..len {
                dst[at(k)] = (sum / window) as u8;
                sum += sample(k as isize + r as isize + 1);
                sum -= sample(k as isize - r as isize);
            }
        }
    }
}

/// Unit-variance normal samples for per-pixel noise: drawing a fresh one per pixel would cost more
/// than the rendering, so each frame reads this fixed table (the same in every run) in order from an
/// offset that the caller's seeded generator picks. In order, because random strides through a
/// 256 KB table miss the cache on nearly every pixel.
struct NoiseTable {
    samples: &'static [f32],
    at: usize,
}

const NOISE_TABLE_LEN: usize = 1 << 16;

fn noise_samples() -> &'static [f32] {
    static SAMPLES: std::sync::OnceLock<Vec<f32>> = std::sync::OnceLock::new();
    SAMPLES.get_or_init(|| {
        let mut rng = <ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0x5eed);
        (0..NOISE_TABLE_LEN).map(|_| crate::estimator::gauss(&mut rng) as f32).collect()
    })
}

impl NoiseTable {
    fn new(rng: &mut ChaCha8Rng) -> Self {
        Self { samples: noise_samples(), at: rng.random_range(0..NOISE_TABLE_LEN) }
    }

    /// The next `out.len()` samples times `scale` (zeros when it is zero).
    fn fill(&mut self, out: &mut [f32], scale: f32) {
        if scale == 0.0 {
            out.fill(0.0);
            return;
        }
        let mut done = 0;
        while done < out.len() {
            let take = (out.len() - done).min(NOISE_TABLE_LEN - self.at);
            for (o, &x) in out[done..done + take].iter_mut().zip(&self.samples[self.at..self.at + take]) {
                *o = x * scale;
            }
            done += take;
            self.at = (self.at + take) & (NOISE_TABLE_LEN - 1);
        }
    }

    fn next(&mut self) -> f64 {
        self.at = (self.at + 1) & (NOISE_TABLE_LEN - 1);
        f64::from(self.samples[self.at])
    }
}

fn base_colour(surface: Surface, world: &World) -> [f64; 3] {
    match surface {
        Surface::Floor => [110.0, 110.0, 105.0],
        Surface::Wall => [175.0, 170.0, 160.0],
        Surface::Box(i) => match world.boxes.get(i).map(|b| b.kind.as_str()) {
            Some("cardboard") => [170.0, 130.0, 85.0],
            Some("tank") => [150.0, 160.0, 170.0],
            Some("pipe") => [120.0, 90.0, 80.0],
            _ => [140.0, 140.0, 130.0],
        },
    }
}

/// A colour image and the markers truly visible in it.
#[derive(Debug, Clone)]
pub struct ColourFrame {
    /// The image (`rgb8`).
    pub image: Image,
    /// Ground truth of every marker fully visible (in view, facing the camera, not occluded):
    /// corners in OpenCV's order and poses, for tests of the detector.
    pub markers: Vec<MarkerDetection>,
}

/// Renders a colour image (`rgb8`) from `world_from_camera`, with its marker ground truth.
pub fn render(
    scene: &Scene,
    camera: &Pinhole,
    world_from_camera: &Isometry3<f64>,
    colour: &ColourModel,
    rng: &mut ChaCha8Rng,
    header: &Header,
) -> ColourFrame {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let mut data = vec![0u8; w * h * 3];
    let g = raster::rasterize(&scene.faces, camera, &world_from_camera.inverse());
    let mut table = NoiseTable::new(rng);
    let amplitude = colour.noise as f32;
    shade::shade(scene, camera, world_from_camera, &g, &mut data, |row| table.fill(row, amplitude));
    box_blur(&mut data, w, h, 3, colour.blur_px as usize);
    let markers = scene.visible_markers(&g, camera, world_from_camera);
    ColourFrame {
        image: Image {
            header: header.clone(),
            height: camera.height,
            width: camera.width,
            encoding: "rgb8".into(),
            is_bigendian: 0,
            step: camera.width * 3,
            data,
        },
        markers,
    }
}

/// Renders a depth image (`16UC1`, millimetres along the optical axis, 0 = no data).
pub fn render_depth(
    scene: &Scene,
    camera: &Pinhole,
    world_from_camera: &Isometry3<f64>,
    model: &DepthModel,
    rng: &mut ChaCha8Rng,
    header: &Header,
) -> Image {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let mut data = vec![0u8; w * h * 2];
    let camera_from_world = world_from_camera.inverse();
    let g = raster::rasterize(&scene.faces, camera, &camera_from_world);
    let mut table = NoiseTable::new(rng);
    // Per face its normal in the camera frame, per column and row the ray's x and y (z = 1): the
    // pixel loop is then a few multiply-adds, with no rotation and no square root.
    let normals: Vec<Vector3<f64>> =
        scene.faces.iter().map(|f| camera_from_world.rotation * f.normal).collect();
    let ray_x: Vec<f64> = (0..w).map(|u| (u as f64 + 0.5 - camera.cx) / camera.fx).collect();
    let grazing_cos2 = model.grazing_cos.max(0.0).powi(2);
    for v in 0..h {
        let ray_y = (v as f64 + 0.5 - camera.cy) / camera.fy;
        for (u, &x) in ray_x.iter().enumerate() {
            let i = v * w + u;
            let face = g.face[i];
            if face == NO_FACE {
                continue;
            }
            let z = g.z(i);
            // |cos| of the angle between the ray and the face's normal, compared squared.
            let n = &normals[face as usize];
            let dot = n.x * x + n.y * ray_y + n.z;
            let len2 = x * x + ray_y * ray_y + 1.0;
            if z < model.min_m || z > model.max_m || dot * dot < grazing_cos2 * len2 {
                continue;
            }
            let noisy = z + table.next() * model.noise_per_m * z * z;
            let mm = (noisy * 1000.0).round().clamp(1.0, f64::from(u16::MAX)) as u16;
            data[i * 2..i * 2 + 2].copy_from_slice(&mm.to_le_bytes());
        }
    }
    // A small fraction of pixels drop out at random, as structured light does on dark or shiny spots.
    for _ in 0..(w * h / 400) {
        let i = rng.random_range(0..w * h);
        data[i * 2] = 0;
        data[i * 2 + 1] = 0;
    }
    Image {
        header: header.clone(),
        height: camera.height,
        width: camera.width,
        encoding: "16UC1".into(),
        is_bigendian: 0,
        step: camera.width * 2,
        data,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};
    use rand::SeedableRng;
    use uav_autonomy::aruco::Predefined;

    fn arena() -> World {
        let dir = uav_protocol::config::source_config_dir().unwrap();
        World::load(&dir.join("worlds/arena_5x5.json")).unwrap()
    }

    fn pixel(img: &Image, u: usize, v: usize) -> [u8; 3] {
        let i = (v * img.width as usize + u) * 3;
        [img.data[i], img.data[i + 1], img.data[i + 2]]
    }

    fn depth_mm(img: &Image, u: usize, v: usize) -> u16 {
        let i = (v * img.width as usize + u) * 2;
        u16::from_le_bytes([img.data[i], img.data[i + 1]])
    }

    /// A camera 1 m in front of arena marker 1 (on stack_center's -y face at (2.5, 2.2, 0.9)),
    /// looking at it.
    fn facing_marker_1() -> Isometry3<f64> {
        let body = Isometry3::from_parts(
            Translation3::new(2.5, 1.2, 0.9),
            UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2),
        );
        body * forward_camera(Vector3::zeros(), 0.0)
    }

    #[test]
    fn depth_sees_the_box_face_at_its_distance() {
        let world = arena();
        let scene = Scene::new(&world, Dictionary::predefined(Predefined::Dict4x4_50));
        let cam = Pinhole::from_hfov(424, 240, 87.0);
        let model = DepthModel { noise_per_m: 0.0, ..DepthModel::default() };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let img = render_depth(&scene, &cam, &facing_marker_1(), &model, &mut rng, &Header::default());
        // The face is at y = 2.2; the camera at y = 1.2: 1 m straight ahead.
        let centre = depth_mm(&img, 212, 120);
        assert!((i32::from(centre) - 1000).abs() <= 2, "{centre} mm");
        assert_eq!(img.encoding, "16UC1");
        assert_eq!(img.data.len(), 424 * 240 * 2);
    }

    #[test]
    fn the_marker_is_drawn_with_its_bits() {
        let world = arena();
        let dict = Dictionary::predefined(Predefined::Dict4x4_50);
        let scene = Scene::new(&world, dict);
        let cam = Pinhole::from_hfov(640, 480, 69.0);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let frame =
            render(&scene, &cam, &facing_marker_1(), &ColourModel::default(), &mut rng, &Header::default());
        let img = frame.image;
        // 0.2 m at 1 m: 0.2 * fx px wide, 6 cells; sample each data cell's centre.
        let side_px = 0.2 * cam.fx;
        // Ground truth: marker 1, dead ahead at 1 m, corners in OpenCV's order (TL first).
        assert_eq!(frame.markers.len(), 1);
        let truth = &frame.markers[0];
        assert_eq!(truth.marker_id, 1);
        assert!((truth.camera_from_marker.position.z - 1.0).abs() < 1e-9);
        let (cx, cy) = (cam.cx - 0.5, cam.cy - 0.5);
        assert!((truth.corners_px[0] - (cx - side_px / 2.0)).abs() < 1e-6, "TL x");
        assert!((truth.corners_px[1] - (cy - side_px / 2.0)).abs() < 1e-6, "TL y");
        assert!((truth.corners_px[2] - (cx + side_px / 2.0)).abs() < 1e-6, "TR x");
        assert!((truth.corners_px[5] - (cy + side_px / 2.0)).abs() < 1e-6, "BR y");
        let cell_px = side_px / 6.0;
        let (u0, v0) = (cam.cx - side_px / 2.0, cam.cy - side_px / 2.0);
        for row in 0..6 {
            for col in 0..6 {
                let u = (u0 + (col as f64 + 0.5) * cell_px) as usize;
                let v = (v0 + (row as f64 + 0.5) * cell_px) as usize;
                // Black cells stay under 25 grey levels; white ones, even in shade, well above 60.
                let white = pixel(&img, u, v)[0] > 60;
                assert_eq!(Some(white), dict.printed_cell(1, row, col), "cell ({row}, {col})");
            }
        }
        // The white margin just outside the black border.
        let u = (u0 - cell_px / 2.0) as usize;
        assert!(pixel(&img, u, cam.cy as usize)[0] > 60);
    }

    /// Distance along `dir` (camera z = 1 scaled) to the first box or hall surface, by plain ray
    /// casting: an independent reference for the rasterizer.
    fn ray_cast_depth(world: &World, origin: &Point3<f64>, dir: &Vector3<f64>) -> f64 {
        let mut best = f64::INFINITY;
        for axis in 0..3 {
            for plane in [world.bounds.min[axis], world.bounds.max[axis]] {
                let t = (plane - origin[axis]) / dir[axis];
                if t > 0.0 {
                    best = best.min(t);
                }
            }
        }
        for b in &world.boxes {
            let r = b.rotation();
            let o = r.inverse() * (origin - Point3::from(b.center));
            let d = r.inverse() * dir;
            let h = b.half_extents();
            let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
            for a in 0..3 {
                let (ta, tb) = ((-h[a] - o[a]) / d[a], (h[a] - o[a]) / d[a]);
                t0 = t0.max(ta.min(tb));
                t1 = t1.min(ta.max(tb));
            }
            if t0 <= t1 && t0 > 0.0 {
                best = best.min(t0);
            }
        }
        best
    }

    #[test]
    fn rasterized_depth_matches_ray_casting() {
        let dir = uav_protocol::config::source_config_dir().unwrap();
        let world = World::load(&dir.join("worlds/plant_20x10.json")).unwrap();
        let scene = Scene::new(&world, Dictionary::predefined(Predefined::Dict4x4_50));
        let cam = Pinhole::from_hfov(424, 240, 87.0);
        let model = DepthModel { noise_per_m: 0.0, grazing_cos: 0.0, min_m: 0.0, max_m: 100.0 };
        for (x, y, z, yaw) in [(4.0, 4.5, 1.5, 1.3), (1.2, 5.0, 1.5, 0.0), (10.0, 5.0, 2.0, 3.0)] {
            let body = Isometry3::from_parts(
                Translation3::new(x, y, z),
                UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
            );
            let pose = body * forward_camera(Vector3::new(0.1, 0.0, 0.0), 10.0);
            let mut rng = ChaCha8Rng::seed_from_u64(1);
            let img = render_depth(&scene, &cam, &pose, &model, &mut rng, &Header::default());
            let origin = Point3::from(pose.translation.vector);
            let (mut checked, mut worst) = (0, 0.0f64);
            for v in (3..240).step_by(17) {
                for u in (5..424).step_by(23) {
                    let mm = depth_mm(&img, u, v);
                    if mm == 0 {
                        continue; // a random dropout
                    }
                    let ray = Vector3::new(
                        (u as f64 + 0.5 - cam.cx) / cam.fx,
                        (v as f64 + 0.5 - cam.cy) / cam.fy,
                        1.0,
                    );
                    let expected = ray_cast_depth(&world, &origin, &(pose.rotation * ray));
                    worst = worst.max((f64::from(mm) / 1000.0 - expected).abs());
                    checked += 1;
                }
            }
            assert!(checked > 100, "{checked} pixels checked");
            assert!(worst < 0.002, "pose ({x}, {y}): worst difference {worst:.4} m");
        }
    }

    #[test]
    fn an_occluded_marker_is_not_in_the_truth() {
        let mut world = arena();
        // A crate between the camera (y = 1.2) and marker 1 (y = 2.2).
        world.boxes.push(uav_autonomy::world::WorldBox {
            name: "crate".into(),
            kind: "cardboard".into(),
            center: [2.5, 1.7, 0.9],
            size: [0.3, 0.2, 0.3],
            yaw_deg: 0.0,
        });
        let scene = Scene::new(&world, Dictionary::predefined(Predefined::Dict4x4_50));
        let cam = Pinhole::from_hfov(640, 480, 69.0);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let frame =
            render(&scene, &cam, &facing_marker_1(), &ColourModel::default(), &mut rng, &Header::default());
        assert!(frame.markers.is_empty(), "{:?}", frame.markers);
        // Seen from behind its box, a marker is not visible either.
        let behind = Isometry3::from_parts(
            Translation3::new(2.5, 3.5, 0.9),
            UnitQuaternion::from_euler_angles(0.0, 0.0, -std::f64::consts::FRAC_PI_2),
        ) * forward_camera(Vector3::zeros(), 0.0);
        let scene = Scene::new(&arena(), Dictionary::predefined(Predefined::Dict4x4_50));
        let frame = render(&scene, &cam, &behind, &ColourModel::default(), &mut rng, &Header::default());
        assert!(frame.markers.iter().all(|m| m.marker_id != 1));
    }

    #[test]
    fn blur_averages_and_keeps_flat_regions() {
        let mut flat = vec![100u8; 10 * 4 * 3];
        box_blur(&mut flat, 10, 4, 3, 2);
        assert!(flat.iter().all(|&v| v == 100));
        let mut edge: Vec<u8> = (0..10).flat_map(|x| if x < 5 { [0u8; 3] } else { [255u8; 3] }).collect();
        box_blur(&mut edge, 10, 1, 3, 1);
        assert_eq!(edge[4 * 3], 85, "one of three neighbours is white");
        assert_eq!(edge[5 * 3], 170);
    }

    #[test]
    fn info_carries_the_intrinsics() {
        let cam = Pinhole::from_hfov(640, 480, 90.0);
        let info = cam.info(Header::default());
        assert!((info.k[0] - 320.0).abs() < 1e-9 && (info.k[2] - 319.5).abs() < 1e-9);
        assert_eq!(info.distortion_model, "plumb_bob");
    }
}
