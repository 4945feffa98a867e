//! The simulator's cameras on Zenoh, where a camera driver would publish them.

use std::time::Duration;

use tokio::sync::watch;
use uav_protocol::keys;
use uav_protocol::testing::loopback_pair;
use uav_sim::Simulation;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn images_and_intrinsics_arrive_on_the_sensor_keys() {
    let run = async {
        let mut config = super::flight::config(uav_sim::px4::Profile::Gps);
        config.speed = 1.0;
        let sim = Simulation::new(super::flight::arena(), &config).unwrap();
        let (sim_bus, drone_bus, _) = loopback_pair().await.unwrap();
        let id = uav_sim::vehicle_id(0);
        let rgb = drone_bus.subscriber(&keys::rgb(&id)).await.unwrap();
        let depth = drone_bus.subscriber(&keys::depth(&id)).await.unwrap();
        let info = drone_bus.subscriber(&keys::rgb_info(&id)).await.unwrap();
        let (stop, stop_rx) = watch::channel(false);
        let task = tokio::spawn(async move {
            let end = uav_sim::run(sim, &config, &sim_bus, stop_rx).await;
            sim_bus.close().await.unwrap();
            end
        });
        let image = rgb.recv().await.unwrap().msg;
        assert_eq!((image.width, image.height, image.encoding.as_str()), (640, 480, "rgb8"));
        assert_eq!(image.data.len(), 640 * 480 * 3);
        assert!(image.data.iter().any(|&b| b > 0), "not black");
        let d = depth.recv().await.unwrap().msg;
        assert_eq!((d.width, d.height, d.encoding.as_str()), (424, 240, "16UC1"));
        let k = info.recv().await.unwrap().msg;
        assert_eq!((k.width, k.height), (640, 480));
        assert!(k.k[0] > 100.0 && k.distortion_model == "plumb_bob");
        stop.send_replace(true);
        task.await.unwrap().unwrap();
    };
    tokio::time::timeout(Duration::from_secs(30), run).await.unwrap();
}

/// The camera dropout fault: the chosen camera delivers nothing for the fault's duration.
#[test]
fn a_depth_dropout_silences_only_the_depth_camera() {
    use uav_sim::faults::{Fault, FaultKind};
    let mut config = super::flight::config(uav_sim::px4::Profile::Gps);
    config.cameras.as_mut().unwrap().rgb.rate_hz = 5.0;
    config.cameras.as_mut().unwrap().depth.rate_hz = 5.0;
    let mut sim = Simulation::new(super::flight::arena(), &config).unwrap();
    sim.set_faults(vec![Fault {
        at_ns: 1_000_000_000,
        vehicle: None,
        kind: FaultKind::CameraDropout { duration_ns: 1_000_000_000, rgb: false, depth: true },
    }]);
    let mut frames = Vec::new();
    while sim.now_ns() < 3_000_000_000 {
        sim.step();
        frames.extend(sim.due_frames().into_iter().map(|f| (f.kind, f.image.header.stamp.as_ns())));
    }
    let during = |kind| {
        frames.iter().filter(|(k, t)| *k == kind && (1_000_000_000..2_000_000_000).contains(t)).count()
    };
    assert_eq!(during(uav_sim::CameraKind::Depth), 0, "{frames:?}");
    assert_eq!(during(uav_sim::CameraKind::Rgb), 5);
    assert!(
        frames.iter().any(|(k, t)| *k == uav_sim::CameraKind::Depth && *t >= 2_000_000_000),
        "depth comes back"
    );
}
