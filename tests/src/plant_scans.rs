//! Depth scans of the plant world along its exploration route, rendered by the simulator's depth
//! camera (D435-like, 424x240, noise and dropouts): the common input of the map benchmark and the
//! map accuracy test.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use uav_autonomy::aruco::{Dictionary, Predefined};
use uav_autonomy::camera_mount::forward_camera;
use uav_autonomy::map::depth::{DepthFilter, DepthPixels, world_points};
use uav_autonomy::map::pcd;
use uav_autonomy::world::World;
use uav_drone::camera_info::camera_model;
use uav_protocol::msg::Header;
use uav_sim::camera::{DepthModel, Pinhole, Scene, render_depth};

/// The plant world as shipped.
pub fn plant() -> World {
    let dir = uav_protocol::config::source_config_dir().expect("config dir");
    World::load(&dir.join("worlds/plant_20x10.json")).expect("plant world")
}

/// One scan: the sensor's pose and its points in the sensor frame.
pub type Scan = pcd::Scan;

/// `n` body poses along the exploration points in order, the heading along the route swinging
/// 45 degrees either way so the camera sweeps the aisles.
pub fn route(world: &World, n: usize) -> Vec<Isometry3<f64>> {
    let pts: Vec<Vector3<f64>> = world.exploration_points.iter().map(|p| Vector3::from(*p)).collect();
    let legs: Vec<f64> = pts.windows(2).map(|w| (w[1] - w[0]).norm()).collect();
    let total: f64 = legs.iter().sum();
    (0..n)
        .map(|i| {
            let mut s = total * i as f64 / n.max(1) as f64;
            let mut leg = 0;
            while leg + 1 < legs.len() && s > legs[leg] {
                s -= legs[leg];
                leg += 1;
            }
            let (a, b) = (pts[leg], pts[leg + 1]);
            let d = b - a;
            let p = a + d * (s / legs[leg]).min(1.0);
            let yaw = d.y.atan2(d.x) + 45f64.to_radians() * (i as f64 * 0.3).sin();
            Isometry3::from_parts(Translation3::from(p), UnitQuaternion::from_euler_angles(0.0, 0.0, yaw))
        })
        .collect()
}

/// `n` scans of the plant: depth frames rendered along `route`, back-projected in the camera frame,
/// with the camera's world pose as the viewpoint (as a PCD file carries it).
pub fn scans(n: usize, seed: u64) -> Vec<Scan> {
    scans_with(n, seed, &DepthModel::default())
}

/// [`scans`] through the depth model `depth`: with zero noise, the surface points the camera sees.
pub fn scans_with(n: usize, seed: u64, depth: &DepthModel) -> Vec<Scan> {
    let world = plant();
    let scene = Scene::new(&world, Dictionary::predefined(Predefined::Dict4x4_50));
    let cam = Pinhole::from_hfov(424, 240, 87.0);
    let k = camera_model(&cam.info(Header::default()));
    let mount = forward_camera(Vector3::new(0.1, 0.0, 0.0), 0.0);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut points = Vec::new();
    route(&world, n)
        .into_iter()
        .map(|body| {
            let world_from_camera = body * mount;
            let image = render_depth(&scene, &cam, &world_from_camera, depth, &mut rng, &Header::default());
            let pixels = DepthPixels::from_encoding(&image.encoding, &image.data).expect("16UC1");
            let width =
                world_points(pixels, &k, &Isometry3::identity(), &DepthFilter::default(), &mut points)
                    .expect("frame");
            Scan { world_from_sensor: world_from_camera, points: points.clone(), width: Some(width) }
        })
        .collect()
}

/// Distance from `p` to the nearest surface of the world (a box face, the floor, a wall), m.
pub fn surface_distance(world: &World, p: &Point3<f64>) -> f64 {
    let hall = (0..3)
        .map(|i| (p[i] - world.bounds.min[i]).abs().min((world.bounds.max[i] - p[i]).abs()))
        .fold(f64::INFINITY, f64::min);
    world.boxes.iter().map(|b| b.signed_distance(p).abs()).fold(hall, f64::min)
}
