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
