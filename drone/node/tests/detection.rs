//! The detection node: images the simulator renders of the plant's first marker become detections
//! with world poses (eq. 2), a fused target, and viewpoints (eqs. 3-4) within the acceptance
//! tolerances of the ideal ones computed from the true marker pose; the same from the node on the
//! deterministic host.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use uav_autonomy::aruco::{Dictionary, Predefined};
use uav_autonomy::inspection::viewpoints;
use uav_autonomy::world::{World, marker_frame};
use uav_drone::config::{DroneConfig, RawDroneConfig};
use uav_drone::nodes::detection::{self, DetectionNode, Perception};
use uav_protocol::clock::NS_PER_S;
use uav_protocol::config::load_validated;
use uav_protocol::lockstep::Lockstep;
use uav_protocol::msg::{Header, InspectionTarget, MarkerDetectionArray, Pose, PoseStamped};
use uav_protocol::{Id, keys};
use uav_sim::camera::{ColourModel, Pinhole, Scene, render};

fn plant() -> World {
    let dir = uav_protocol::config::source_config_dir().unwrap();
    World::load(&dir.join("worlds/plant_20x10.json")).unwrap()
}

/// Body poses 2-3 m in front of marker 1 (on tank_A at (4, 6, 1.5), facing -y), looking at it.
fn views() -> Vec<Isometry3<f64>> {
    [(-0.4, 3.6), (0.0, 3.9), (0.5, 4.1), (0.2, 3.3)]
        .iter()
        .map(|&(dx, y)| {
            let yaw = (6.0f64 - y).atan2(-dx);
            Isometry3::from_parts(
                Translation3::new(4.0 + dx, y, 1.5),
                UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
            )
        })
        .collect()
}

fn marker_truth(world: &World) -> Isometry3<f64> {
    let m = &world.markers[0];
    marker_frame(Vector3::from(m.center), Vector3::from(m.normal))
}

#[test]
fn images_become_a_target_with_viewpoints_within_tolerance() {
    let world = plant();
    let config: DroneConfig = load_validated::<RawDroneConfig>(None).unwrap();
    let scene = Scene::new(&world, Dictionary::predefined(Predefined::Dict4x4_50));
    let cam = Pinhole::from_hfov(640, 480, 69.0);
    let model = uav_drone::camera_info::camera_model(&cam.info(Header::default()));
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut perception = Perception::new(config.detection.clone(), config.cameras.body_from_rgb);
    let truth = marker_truth(&world);
    let noisy = ColourModel { noise: 3.0, blur_px: 0 };
    let mut last = None;
    for (i, body) in views().iter().enumerate() {
        let header = Header::new(i as u64 * NS_PER_S, "uav1/rgb_optical");
        let frame = render(&scene, &cam, &(body * config.cameras.body_from_rgb), &noisy, &mut rng, &header);
        let (array, fused) = perception.process(&frame.image, &model, Some(body), None).unwrap();
        assert_eq!(array.detections.len(), 1, "view {i}");
        let d = &array.detections[0];
        assert_eq!(d.marker_id, 1);
        let w = d.world_from_marker.to_isometry().unwrap();
        let dp = (w.translation.vector - truth.translation.vector).norm();
        let dr = w.rotation.angle_to(&truth.rotation).to_degrees();
        assert!(dp < 0.05 && dr < 3.0, "view {i}: world pose off by {dp:.3} m, {dr:.2} deg");
        // The corners the detector found are the renderer's truth.
        let t = &frame.markers[0].corners_px;
        let corner_err = (0..8).map(|k| (d.corners_px[k] - t[k]).abs()).fold(0.0, f64::max);
        assert!(corner_err < 0.5, "view {i}: corners off by {corner_err:.2} px");
        last = fused.into_iter().next();
    }
    // Without a body pose the camera-frame pose still goes out; the world pose is marked unknown.
    let body = views()[1];
    let header = Header::new(9 * NS_PER_S, "uav1/rgb_optical");
    let frame = render(&scene, &cam, &(body * config.cameras.body_from_rgb), &noisy, &mut rng, &header);
    let (array, placed) = Perception::new(config.detection.clone(), config.cameras.body_from_rgb)
        .process(&frame.image, &model, None, None)
        .unwrap();
    assert_eq!(array.detections.len(), 1);
    assert!(array.detections[0].world_from_marker.position.x.is_nan() && placed.is_empty());
    assert!(array.detections[0].camera_from_marker.position.z > 1.5);
    let (id, fused) = last.unwrap();
    assert_eq!(id, 1);
    assert!(perception.fusion.is_target(&fused), "{} agreeing sightings", fused.inliers);
    let (want, want_square) = viewpoints::ideal(&truth, 2.0, 1.0);
    let (got, got_square) = viewpoints::ideal(&fused.world_from_marker, 2.0, 1.0);
    for (g, w) in std::iter::once((&got, &want)).chain(got_square.iter().zip(&want_square)) {
        let dp = (g.position - w.position).norm();
        let dyaw = (g.yaw_rad - w.yaw_rad).abs().to_degrees();
        assert!(dp < 0.2 && dyaw < 10.0, "{}: {dp:.3} m, {dyaw:.2} deg from the ideal", g.name);
    }
}

#[test]
fn the_node_publishes_detections_and_a_target_in_lockstep() {
    let world = plant();
    let config: DroneConfig = load_validated::<RawDroneConfig>(None).unwrap();
    let id = Id::new("4").unwrap();
    let stats = std::sync::Arc::new(detection::DetectionStats::default());
    let mut host = Lockstep::new();
    host.add(Box::new(DetectionNode::new(
        id.clone(),
        config.detection.clone(),
        config.cameras.clone(),
        (world.bounds, world.drone.radius_m),
        config.mapping.map.clone(),
        stats.clone(),
    )))
    .unwrap();
    let detections = host.tap(keys::detections(&id).as_str()).unwrap();
    let targets = host.tap(keys::targets(&id).as_str()).unwrap();
    let scene = Scene::new(&world, Dictionary::predefined(Predefined::Dict4x4_50));
    let cam = Pinhole::from_hfov(640, 480, 69.0);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    // One view a second, round the four places, until the target comes (bounded).
    for (k, body) in views().iter().cycle().take(40).enumerate() {
        let t = (k as u64 + 1) * NS_PER_S;
        host.run_until(t, |_| false).unwrap();
        let pose = PoseStamped {
            header: Header::new(t, "world"),
            pose: Pose::new(body.translation.vector, body.rotation),
        };
        host.publish(keys::pose(&id).as_str(), &pose).unwrap();
        host.publish(keys::rgb_info(&id).as_str(), &cam.info(Header::new(t, "uav4/rgb_optical"))).unwrap();
        let header = Header::new(t, "uav4/rgb_optical");
        let frame = render(
            &scene,
            &cam,
            &(body * config.cameras.body_from_rgb),
            &ColourModel::default(),
            &mut rng,
            &header,
        );
        host.publish(keys::rgb(&id).as_str(), &frame.image).unwrap();
        host.run_until(t, |_| false).unwrap();
        if !host.tapped(targets).samples.is_empty() {
            break;
        }
    }
    let seen = host.tapped(detections).decoded::<MarkerDetectionArray>();
    assert!(!seen.is_empty(), "no detections");
    assert!(seen.iter().all(|(_, d)| d.detections.iter().all(|m| m.marker_id == 1)));
    let processed = stats.processed_frames.load(std::sync::atomic::Ordering::Relaxed);
    assert_eq!(processed as usize, seen.len(), "every image searched, each had the marker");
    let (at, target) =
        host.tapped(targets).decoded::<InspectionTarget>().into_iter().next().expect("no target");
    assert!(at <= 8 * NS_PER_S, "the target took {} views", at / NS_PER_S);
    assert_eq!(target.marker_id, 1);
    assert!(target.feasible, "{}", target.reason);
    assert_eq!(target.square.map(|v| v.name), ["TL", "TR", "BR", "BL"].map(String::from));
    let truth = marker_truth(&world);
    let (want, _) = viewpoints::ideal(&truth, 2.0, 1.0);
    let a = &target.approach.position;
    let dp = (nalgebra::Point3::new(a.x, a.y, a.z) - want.position).norm();
    assert!(dp < 0.2, "approach {dp:.3} m from the ideal");
}

/// Body poses from which the plant route sees marker 2 (on wall_W2 at (12.85, 6, 1.5), facing
/// -x), in the order a mission meets them: first from 6-7 m past the end of wall_W1, where the
/// marker spans 12-18 px and its pose is ambiguous (a mission fused it turned by 53 degrees from
/// there), then along the aisle x = 10.5 and across to (11.5, 9.2), up to 65 degrees off its
/// normal. The camera is turned towards the marker give or take 25 degrees, so it lands anywhere
/// across the image.
/// The first views of [`route_views_of_marker_2`], from past the wall only.
const FROM_AFAR: usize = 18;

fn route_views_of_marker_2(rng: &mut ChaCha8Rng) -> Vec<Isometry3<f64>> {
    use rand::Rng;
    let past_the_wall = (0..6).map(|i| (7.0, 7.3 + 0.1 * f64::from(i))).chain((0..12).map(|_| (6.8, 9.0)));
    let aisle = (0..=20).map(|i| (10.5, 1.0 + 0.25 * f64::from(i)));
    let across = (1..=8).map(|i| (10.5 + f64::from(i) / 8.0, 6.0 + 3.2 * f64::from(i) / 8.0));
    past_the_wall
        .chain(aisle)
        .chain(across)
        .map(|(x, y)| {
            let yaw = (6.0 - y).atan2(12.85 - x) + rng.random_range(-25f64..25.0).to_radians();
            Isometry3::from_parts(
                Translation3::new(x, y, 1.5),
                UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
            )
        })
        .collect()
}

#[test]
fn oblique_and_distant_sightings_of_a_marker_fuse_to_its_true_orientation() {
    use uav_autonomy::inspection::fusion::MarkerFusion;
    let world = plant();
    let config: DroneConfig = load_validated::<RawDroneConfig>(None).unwrap();
    let scene = Scene::new(&world, Dictionary::predefined(Predefined::Dict4x4_50));
    let cam = Pinhole::from_hfov(640, 480, 69.0);
    let model = uav_drone::camera_info::camera_model(&cam.info(Header::default()));
    let m = &world.markers[1];
    let truth = marker_frame(Vector3::from(m.center), Vector3::from(m.normal));
    let colour = ColourModel { noise: 2.0, blur_px: 0 };
    let off_deg = |p: &Isometry3<f64>| p.rotation.angle_to(&truth.rotation).to_degrees();
    // The worst target estimate over every run once the marker has been seen from a second
    // direction (the aisle), with both solutions kept and, for comparison, with the best one only;
    // and the worst while it had been seen from past the wall only, where nothing can tell.
    let (mut worst, mut worst_single, mut worst_from_afar) = (0f64, 0f64, 0f64);
    let (mut flipped, mut seen) = (0, 0);
    for seed in 0..12 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let views = route_views_of_marker_2(&mut rng);
        let mut perception = Perception::new(config.detection.clone(), config.cameras.body_from_rgb);
        let mut single = MarkerFusion::new(config.detection.fusion);
        for (i, body) in views.iter().enumerate() {
            let header = Header::new(i as u64 * NS_PER_S, "uav1/rgb_optical");
            let frame =
                render(&scene, &cam, &(body * config.cameras.body_from_rgb), &colour, &mut rng, &header);
            let (array, fused) = perception.process(&frame.image, &model, Some(body), None).unwrap();
            for d in array.detections.iter().filter(|d| d.marker_id == 2) {
                seen += 1;
                let w = d.world_from_marker.to_isometry().unwrap();
                flipped += usize::from(off_deg(&w) > 20.0);
                let f = single.add(2, w).unwrap();
                if single.is_target(&f) && i >= FROM_AFAR {
                    worst_single = worst_single.max(off_deg(&f.world_from_marker));
                }
            }
            for (_, f) in fused.iter().filter(|(id, f)| *id == 2 && perception.fusion.is_target(f)) {
                let w = if i < FROM_AFAR { &mut worst_from_afar } else { &mut worst };
                *w = w.max(off_deg(&f.world_from_marker));
            }
        }
    }
    println!(
        "{flipped} of {seen} sightings turned > 20 deg; worst target estimate {worst:.1} deg \
         (best solutions only: {worst_single:.1} deg; from past the wall only: {worst_from_afar:.1} deg)"
    );
    assert!(flipped > 0, "the views exercise the ambiguity");
    assert!(worst < 5.0, "a target estimate was {worst:.1} degrees off");
}

/// Detections of marker 1, printed at 0.3 m where the default assumes 0.2 m, with the depth image
/// each view's depth camera takes: (positions off the truth, m, orientations off it, degrees, the
/// perception after all views).
fn sized_views(stated_m: Option<f64>) -> (Vec<f64>, Vec<f64>, Perception) {
    use uav_autonomy::inspection::size::DepthView;
    use uav_autonomy::map::depth::DepthPixels;
    use uav_sim::camera::{DepthModel, render_depth};
    let mut world = plant();
    world.markers[0].side_m = 0.3;
    let mut config: DroneConfig = load_validated::<RawDroneConfig>(None).unwrap();
    if let Some(side) = stated_m {
        config.detection.marker_sizes.insert(1, side);
    }
    let scene = Scene::new(&world, Dictionary::predefined(Predefined::Dict4x4_50));
    let (cam, depth_cam) = (Pinhole::from_hfov(640, 480, 69.0), Pinhole::from_hfov(424, 240, 87.0));
    let model = uav_drone::camera_info::camera_model(&cam.info(Header::default()));
    let depth_model = uav_drone::camera_info::camera_model(&depth_cam.info(Header::default()));
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut perception = Perception::new(config.detection.clone(), config.cameras.body_from_rgb);
    let truth = marker_truth(&world);
    let (mut errors, mut turned) = (Vec::new(), Vec::new());
    for (i, body) in views().iter().enumerate() {
        let header = Header::new(i as u64 * NS_PER_S, "uav1/rgb_optical");
        let colour = ColourModel { noise: 2.0, blur_px: 0 };
        let frame = render(&scene, &cam, &(body * config.cameras.body_from_rgb), &colour, &mut rng, &header);
        let world_from_depth = body * config.cameras.body_from_depth;
        let depth =
            render_depth(&scene, &depth_cam, &world_from_depth, &DepthModel::default(), &mut rng, &header);
        let view = DepthView {
            pixels: DepthPixels::from_encoding(&depth.encoding, &depth.data).unwrap(),
            camera: &depth_model,
            world_from_depth,
            noise_per_m: config.detection.depth_noise_per_m,
        };
        let (array, _) = perception.process(&frame.image, &model, Some(body), Some(&view)).unwrap();
        let d = array.detections.iter().find(|d| d.marker_id == 1).expect("marker 1 in view");
        let w = d.world_from_marker.to_isometry().unwrap();
        errors.push((w.translation.vector - truth.translation.vector).norm());
        turned.push(w.rotation.angle_to(&truth.rotation).to_degrees());
    }
    (errors, turned, perception)
}

#[test]
fn a_marker_of_unknown_size_is_measured_with_depth_and_a_wrong_stated_size_is_disputed() {
    let (errors, turned, perception) = sized_views(None);
    let side = perception.side_of(1);
    assert!((side.side_m - 0.3).abs() < 0.01, "measured {:.3} m", side.side_m);
    assert!(side.dispute.is_none());
    // Without depth the 0.2 m default would put it a third nearer: 1 m off at 3 m.
    assert!(errors.iter().all(|e| *e < 0.06), "positions off by {errors:.3?} m");
    // The face's normal from the depth holds the orientation.
    assert!(turned.iter().all(|t| *t < 2.0), "orientations off by {turned:.2?} degrees");
    // The right stated side agrees; a wrong one is disputed and keeps its (wrong) scale.
    assert!(sized_views(Some(0.3)).2.side_of(1).dispute.is_none());
    let (errors, _, perception) = sized_views(Some(0.2));
    let side = perception.side_of(1);
    assert_eq!(side.side_m, 0.2);
    let why = side.dispute.expect("disputed");
    assert!(why.contains("states a side of 0.200 m"), "{why}");
    assert!(errors.iter().all(|e| *e > 0.5), "the stated side misplaces it: {errors:.3?}");
}
