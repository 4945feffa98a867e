//! RGB and depth cameras rendered from the world by ray casting: the floor, the hall's walls (the
//! world bounds), the boxes, and the markers drawn from the real ArUco dictionary bits with their
//! white margin, at their true size and pose. Box faces are shaded (Lambert plus ambient) with a
//! procedural texture so images are not trivially clean; depth has noise growing with the square of
//! range and drops pixels at grazing angles and outside the sensor's range, like a RealSense D435.
//!
//! Frames: camera optical (x right, y down, z forward); the camera sits on the body through
//! `body_from_camera`. Marker frame as OpenCV's ArUco: x right, y up, z out of the face.

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use uav_autonomy::aruco::Dictionary;
use uav_autonomy::world::World;
use uav_protocol::msg::{CameraInfo, Header, Image};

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

    /// `sensor_msgs/CameraInfo` for this camera.
    pub fn info(&self, header: Header) -> CameraInfo {
        CameraInfo {
            header,
            height: self.height,
            width: self.width,
            k: [self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0],
            p: [self.fx, 0.0, self.cx, 0.0, 0.0, self.fy, self.cy, 0.0, 0.0, 0.0, 1.0, 0.0],
            ..CameraInfo::default()
        }
    }
}

/// `body_from_camera` for a camera at `position_m` (body FLU) looking along body x, tilted down by
/// `pitch_down_deg`.
pub fn forward_camera(position_m: Vector3<f64>, pitch_down_deg: f64) -> Isometry3<f64> {
    // Optical axes in body FLU: x right = -y, y down = -z, z forward = x.
    let optical = Rotation3::from_basis_unchecked(&[-Vector3::y(), -Vector3::z(), Vector3::x()]);
    let pitch = Rotation3::from_axis_angle(&Vector3::y_axis(), pitch_down_deg.to_radians());
    Isometry3::from_parts(
        Translation3::from(position_m),
        UnitQuaternion::from_rotation_matrix(&(pitch * optical)),
    )
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Surface {
    Floor,
    Wall,
    /// Index into the world's boxes.
    Box(usize),
}

#[derive(Debug, Clone, Copy)]
struct Hit {
    t: f64,
    point: Point3<f64>,
    normal: Vector3<f64>,
    surface: Surface,
}

/// A marker prepared for drawing: its frame and its printed cells.
#[derive(Debug, Clone)]
struct MarkerQuad {
    box_index: usize,
    world_from_marker: Isometry3<f64>,
    /// Side of the black square, m.
    side_m: f64,
    id: u32,
}

/// A box prepared for ray casting: the trigonometry done once.
#[derive(Debug, Clone)]
struct BoxShape {
    center: Point3<f64>,
    box_from_world: nalgebra::Matrix3<f64>,
    world_from_box: nalgebra::Matrix3<f64>,
    half: Vector3<f64>,
    radius: f64,
}

/// The world as the cameras see it.
#[derive(Debug, Clone)]
pub struct Scene {
    world: World,
    boxes: Vec<BoxShape>,
    markers: Vec<MarkerQuad>,
    dictionary: &'static Dictionary,
}

/// The marker frame (x right as seen from the front, y up, z out of the face) for a face normal.
pub fn marker_frame(center: Vector3<f64>, normal: Vector3<f64>) -> Isometry3<f64> {
    let z = normal.normalize();
    let up = if z.z.abs() > 0.9 { Vector3::y() } else { Vector3::z() };
    let x = up.cross(&z).normalize();
    let y = z.cross(&x);
    let r = Rotation3::from_basis_unchecked(&[x, y, z]);
    Isometry3::from_parts(Translation3::from(center), UnitQuaternion::from_rotation_matrix(&r))
}

impl Scene {
    /// The scene of `world` with markers from `dictionary`.
    pub fn new(world: &World, dictionary: &'static Dictionary) -> Self {
        let markers = world
            .markers
            .iter()
            .filter_map(|m| {
                let box_index = world.boxes.iter().position(|b| b.name == m.on_box)?;
                Some(MarkerQuad {
                    box_index,
                    world_from_marker: marker_frame(Vector3::from(m.center), Vector3::from(m.normal)),
                    side_m: m.side_m,
                    id: m.id,
                })
            })
            .collect();
        let boxes = world
            .boxes
            .iter()
            .map(|b| {
                let r = b.rotation();
                BoxShape {
                    center: Point3::from(b.center),
                    box_from_world: *r.inverse().matrix(),
                    world_from_box: *r.matrix(),
                    half: b.half_extents(),
                    radius: b.half_extents().norm(),
                }
            })
            .collect();
        Self { world: world.clone(), boxes, markers, dictionary }
    }

    /// Follows a changed world (a box that appeared: the obstacle fault).
    pub fn set_world(&mut self, world: &World) {
        *self = Self::new(world, self.dictionary);
    }

    /// Each box's footprint in the image, `[u_min, u_max, v_min, v_max]` in pixels, found once per
    /// frame from its corners: a pixel only tests the boxes whose footprint covers it. A box behind
    /// the camera has none; one that straddles the image plane covers everything.
    fn footprints(&self, camera: &Pinhole, world_from_camera: &Isometry3<f64>) -> Vec<(usize, [u32; 4])> {
        let full = [0, camera.width.saturating_sub(1), 0, camera.height.saturating_sub(1)];
        let mut out = Vec::new();
        for (i, b) in self.world.boxes.iter().enumerate() {
            let corners = b.corners().map(|c| world_from_camera.inverse_transform_point(&c));
            if corners.iter().all(|c| c.z <= 0.0) {
                continue;
            }
            if corners.iter().any(|c| c.z <= 0.05) {
                out.push((i, full));
                continue;
            }
            let (mut u0, mut u1, mut v0, mut v1) =
                (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
            for c in &corners {
                let (u, v) = (camera.fx * c.x / c.z + camera.cx, camera.fy * c.y / c.z + camera.cy);
                u0 = u0.min(u);
                u1 = u1.max(u);
                v0 = v0.min(v);
                v1 = v1.max(v);
            }
            let clamp = |x: f64, max: u32| x.clamp(0.0, f64::from(max)) as u32;
            if u1 < 0.0 || v1 < 0.0 || u0 > f64::from(camera.width) || v0 > f64::from(camera.height) {
                continue;
            }
            out.push((
                i,
                [
                    clamp(u0.floor() - 1.0, full[1]),
                    clamp(u1.ceil() + 1.0, full[1]),
                    clamp(v0.floor() - 1.0, full[3]),
                    clamp(v1.ceil() + 1.0, full[3]),
                ],
            ));
        }
        out
    }

    /// The nearest surface along `dir` from `origin` for pixel column `u`, testing the boxes of
    /// `row` (the footprints that cover this pixel row).
    fn cast(
        &self,
        origin: &Point3<f64>,
        dir: &Vector3<f64>,
        row: &[(usize, [u32; 4])],
        u: u32,
    ) -> Option<Hit> {
        // Only the ray parameter and what was hit are tracked; the hit point and normal are built
        // once, for the winner.
        let (mut best_t, mut best_normal, mut best_surface) =
            (f64::INFINITY, Vector3::zeros(), Surface::Wall);
        // The hall: floor, walls and ceiling at the bounds, facing inwards. From inside it a ray can
        // only reach, on each axis, the wall it heads towards.
        let (lo, hi) = (self.world.bounds.min, self.world.bounds.max);
        for axis in 0..3 {
            if dir[axis].abs() < 1e-12 {
                continue;
            }
            let (plane, inward) = if dir[axis] < 0.0 { (lo[axis], 1.0) } else { (hi[axis], -1.0) };
            let t = (plane - origin[axis]) / dir[axis];
            if t > 1e-6 && t < best_t {
                best_t = t;
                best_normal = Vector3::zeros();
                best_normal[axis] = inward;
                best_surface = if axis == 2 && inward > 0.0 { Surface::Floor } else { Surface::Wall };
            }
        }
        let inv_len2 = 1.0 / dir.norm_squared();
        for &(i, rect) in row {
            if u < rect[0] || u > rect[1] {
                continue;
            }
            let b = &self.boxes[i];
            // Bounding sphere first: most rays miss most boxes, and a box beyond the best hit is out.
            let oc = b.center - origin;
            let along = oc.dot(dir) * inv_len2;
            if (oc - dir * along).norm_squared() > b.radius * b.radius
                || along - b.radius * inv_len2.sqrt() > best_t
            {
                continue;
            }
            let o = b.box_from_world * (-oc);
            let d = b.box_from_world * dir;
            let (mut t_near, mut t_far, mut axis_near, mut sign_near) =
                (f64::NEG_INFINITY, f64::INFINITY, 0, 1.0);
            let mut miss = false;
            for a in 0..3 {
                if d[a].abs() < 1e-12 {
                    if o[a].abs() > b.half[a] {
                        miss = true;
                        break;
                    }
                    continue;
                }
                let inv = 1.0 / d[a];
                let (t1, t2) = ((-b.half[a] - o[a]) * inv, (b.half[a] - o[a]) * inv);
                let (ta, tb, sign) = if t1 < t2 { (t1, t2, -1.0) } else { (t2, t1, 1.0) };
                if ta > t_near {
                    t_near = ta;
                    axis_near = a;
                    sign_near = sign;
                }
                t_far = t_far.min(tb);
            }
            if miss || t_near > t_far || t_near <= 1e-6 || t_near >= best_t {
                continue;
            }
            let mut n_local = Vector3::zeros();
            n_local[axis_near] = sign_near;
            best_t = t_near;
            best_normal = b.world_from_box * n_local;
            best_surface = Surface::Box(i);
        }
        best_t.is_finite().then(|| Hit {
            t: best_t,
            point: origin + dir * best_t,
            normal: best_normal,
            surface: best_surface,
        })
    }

    /// Marker shade at a box-face hit: `Some(white)` inside a marker or its white margin.
    fn marker_at(&self, hit: &Hit) -> Option<bool> {
        let Surface::Box(i) = hit.surface else { return None };
        for m in self.markers.iter().filter(|m| m.box_index == i) {
            let local = m.world_from_marker.inverse_transform_point(&hit.point);
            if local.z.abs() > 0.01 {
                continue;
            }
            let cells = self.dictionary.marker_size + 2;
            let cell = m.side_m / cells as f64;
            let half = m.side_m / 2.0;
            // One cell of white margin around the black border, as printed.
            if local.x.abs() > half + cell || local.y.abs() > half + cell {
                continue;
            }
            if local.x.abs() > half || local.y.abs() > half {
                return Some(true);
            }
            let col = (((local.x + half) / cell) as usize).min(cells - 1);
            let row = (((half - local.y) / cell) as usize).min(cells - 1);
            return self.dictionary.printed_cell(m.id, row, col);
        }
        None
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
}

fn texture(p: &Point3<f64>) -> f64 {
    // A cheap, deterministic value noise on a 5 cm lattice: stains and grain on surfaces.
    let q = (p.coords * 20.0).map(|c| c.floor() as i64 as u64);
    let mut h = q.x.wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ q.y.wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ q.z.wrapping_mul(0x1656_67B1_9E37_79F9);
    h ^= h >> 29;
    (h & 0xffff) as f64 / 65_535.0
}

/// Unit-variance normal samples for per-pixel noise: drawing a fresh one per pixel would cost more
/// than the ray cast, so each frame reads this fixed table (the same in every run) from an offset
/// and an odd stride that the caller's seeded generator picks.
struct NoiseTable {
    at: usize,
    stride: usize,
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
        Self {
            at: rng.random_range(0..NOISE_TABLE_LEN),
            stride: rng.random_range(0..NOISE_TABLE_LEN / 2) * 2 + 1,
        }
    }

    fn next(&mut self) -> f64 {
        self.at = (self.at + self.stride) & (NOISE_TABLE_LEN - 1);
        f64::from(noise_samples()[self.at])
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

/// Renders a colour image (`rgb8`) from `world_from_camera`.
pub fn render(
    scene: &Scene,
    camera: &Pinhole,
    world_from_camera: &Isometry3<f64>,
    colour: &ColourModel,
    rng: &mut ChaCha8Rng,
    header: &Header,
) -> Image {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let mut data = vec![0u8; w * h * 3];
    let origin = Point3::from(world_from_camera.translation.vector);
    let r = world_from_camera.rotation;
    let light = Vector3::new(0.3, 0.5, 1.0).normalize();
    let footprints = scene.footprints(camera, world_from_camera);
    let mut row = Vec::with_capacity(footprints.len());
    let mut table = NoiseTable::new(rng);
    let r = r.to_rotation_matrix();
    for v in 0..h {
        row.clear();
        row.extend(footprints.iter().filter(|(_, f)| (f[2]..=f[3]).contains(&(v as u32))));
        for u in 0..w {
            let d_cam = Vector3::new(
                (u as f64 + 0.5 - camera.cx) / camera.fx,
                (v as f64 + 0.5 - camera.cy) / camera.fy,
                1.0,
            );
            let dir = r * d_cam;
            let px = &mut data[(v * w + u) * 3..(v * w + u) * 3 + 3];
            let Some(hit) = scene.cast(&origin, &dir, &row, u as u32) else { continue };
            let rgb = match scene.marker_at(&hit) {
                Some(true) => [235.0; 3],
                Some(false) => [20.0; 3],
                None => base_colour(hit.surface, &scene.world),
            };
            let shade = 0.45 + 0.55 * hit.normal.dot(&light).abs();
            let grain = 0.9 + 0.2 * texture(&hit.point);
            // Luminance noise, the same on the three channels, as a sensor's read noise mostly is.
            let noise = if colour.noise > 0.0 { table.next() * colour.noise } else { 0.0 };
            for c in 0..3 {
                px[c] = (rgb[c] * shade * grain + noise).clamp(0.0, 255.0) as u8;
            }
        }
    }
    Image {
        header: header.clone(),
        height: camera.height,
        width: camera.width,
        encoding: "rgb8".into(),
        is_bigendian: 0,
        step: camera.width * 3,
        data,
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
    let origin = Point3::from(world_from_camera.translation.vector);
    let r = world_from_camera.rotation;
    let footprints = scene.footprints(camera, world_from_camera);
    let mut row = Vec::with_capacity(footprints.len());
    let mut table = NoiseTable::new(rng);
    let r = r.to_rotation_matrix();
    for v in 0..h {
        row.clear();
        row.extend(footprints.iter().filter(|(_, f)| (f[2]..=f[3]).contains(&(v as u32))));
        for u in 0..w {
            let d_cam = Vector3::new(
                (u as f64 + 0.5 - camera.cx) / camera.fx,
                (v as f64 + 0.5 - camera.cy) / camera.fy,
                1.0,
            );
            let dir = r * d_cam;
            let Some(hit) = scene.cast(&origin, &dir, &row, u as u32) else { continue };
            // With the camera-frame z of the ray at 1, the ray parameter is the depth.
            let z = hit.t;
            let cos = hit.normal.dot(&dir.normalize()).abs();
            if z < model.min_m || z > model.max_m || cos < model.grazing_cos {
                continue;
            }
            let noisy = z + table.next() * model.noise_per_m * z * z;
            let mm = (noisy * 1000.0).round().clamp(1.0, f64::from(u16::MAX)) as u16;
            data[(v * w + u) * 2..(v * w + u) * 2 + 2].copy_from_slice(&mm.to_le_bytes());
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
        let img =
            render(&scene, &cam, &facing_marker_1(), &ColourModel::default(), &mut rng, &Header::default());
        // 0.2 m at 1 m: 0.2 * fx px wide, 6 cells; sample each data cell's centre.
        let side_px = 0.2 * cam.fx;
        let cell_px = side_px / 6.0;
        let (u0, v0) = (cam.cx - side_px / 2.0, cam.cy - side_px / 2.0);
        for row in 0..6 {
            for col in 0..6 {
                let u = (u0 + (col as f64 + 0.5) * cell_px) as usize;
                let v = (v0 + (row as f64 + 0.5) * cell_px) as usize;
                let white = pixel(&img, u, v)[0] > 128;
                assert_eq!(Some(white), dict.printed_cell(1, row, col), "cell ({row}, {col})");
            }
        }
        // The white margin just outside the black border.
        let u = (u0 - cell_px / 2.0) as usize;
        assert!(pixel(&img, u, cam.cy as usize)[0] > 128);
    }

    #[test]
    fn info_carries_the_intrinsics() {
        let cam = Pinhole::from_hfov(640, 480, 90.0);
        let info = cam.info(Header::default());
        assert!((info.k[0] - 320.0).abs() < 1e-9 && (info.k[2] - 320.0).abs() < 1e-9);
        assert_eq!(info.distortion_model, "plumb_bob");
    }
}
