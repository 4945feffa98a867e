//! Who may do what, over real Zenoh sessions (QUIC, mutual TLS) with certificates `uav-ground
//! keys` made: a drone, its operator, an observer of the same fleet and a peer of another fleet,
//! each its own session on loopback. The observer reads and commands nothing; the operator
//! commands; the other fleet hears nothing at all.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use uav_protocol::bus::Liveliness;
use uav_protocol::keys::{self, Id, Key, Qos};
use uav_protocol::security::{GROUND, Transport};
use uav_protocol::testing::{free_udp_port, loopback_config_as};
use uav_protocol::{Bus, BusError};

/// How long a member waits for something it should get; what it should not get is given as long.
const WAIT: Duration = Duration::from_secs(2);

fn fleet(name: &str, members: &[&str]) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("uav-access-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    uav_ground::keys::init(&dir, &members.iter().map(ToString::to_string).collect::<Vec<_>>()).unwrap();
    dir
}

async fn join(keys: &std::path::Path, identity: &str, listen: &[String], connect: &[String]) -> Bus {
    let transport = Transport::Secure { keys: keys.to_path_buf(), identity: identity.into() };
    Bus::open(loopback_config_as(listen, connect, &transport).unwrap()).await.unwrap()
}

/// Samples `sub` holds within [`WAIT`].
async fn heard(sub: &uav_protocol::bus::RawSubscriber) -> u64 {
    let mut n = 0;
    let _ = tokio::time::timeout(WAIT, async {
        while sub.recv().await.is_ok() {
            n += 1;
        }
    })
    .await;
    n
}

#[test]
fn an_observer_reads_everything_and_commands_nothing_and_another_fleet_hears_nothing() {
    let ours = fleet("ours", &[GROUND, "uav1", "observer"]);
    let theirs = fleet("theirs", &[GROUND]);
    let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    runtime.block_on(async {
        let endpoint = format!("quic/127.0.0.1:{}", free_udp_port().unwrap());
        let here = std::slice::from_ref(&endpoint);
        let drone = join(&ours, "uav1", here, &[]).await;
        let ground = join(&ours, GROUND, &[], here).await;
        let observer = join(&ours, "observer", &[], here).await;
        let stranger = join(&theirs, GROUND, &[], here).await;

        // Liveliness: a ground token held by the observer does not count as the ground.
        let events = drone.liveliness_events(&Key::all(&keys::GROUND_ALIVE)).await.unwrap();
        let (gid, fake) = (Id::new("station").unwrap(), Id::new("fake").unwrap());
        let _fake = observer.liveliness_token(&keys::ground_alive(&fake)).await.unwrap();
        let _real = ground.liveliness_token(&keys::ground_alive(&gid)).await.unwrap();
        let mut seen = Vec::new();
        let _ = tokio::time::timeout(Duration::from_secs(3), async {
            while let Ok(e) = events.recv().await {
                seen.push(e);
            }
        })
        .await;
        assert_eq!(seen, vec![Liveliness::Alive(gid)], "only the operator's ground token is seen");

        // The drone: a pose stream, a command service that counts what reaches it, a setpoint
        // input, and eyes on the ground's liveliness.
        let commands = drone.raw_queryable("uav/1/cmd").await.unwrap();
        let served = Arc::new(AtomicU64::new(0));
        let counted = served.clone();
        tokio::spawn(async move {
            while let Ok(request) = commands.recv_named().await {
                counted.fetch_add(1, Ordering::Relaxed);
                let _ = request.reply_raw("std_msgs/msg/Empty", vec![0, 1, 0, 0]).await;
            }
        });
        let setpoints = drone.raw_subscriber("uav/1/fc/setpoint", Qos::Reliable).await.unwrap();
        let poses =
            drone.raw_publisher("uav/1/pose", Qos::Reliable, "geometry_msgs/msg/PoseStamped").await.unwrap();
        let publishing = tokio::spawn(async move {
            for _ in 0..2_000 {
                let _ = poses.put(vec![0, 1, 0, 0]).await;
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        });
        let (seen_by_observer, seen_by_stranger) = (
            observer.raw_subscriber("uav/**", Qos::Reliable).await.unwrap(),
            stranger.raw_subscriber("uav/**", Qos::Reliable).await.unwrap(),
        );

        // Reading: the observer hears the drone, the other fleet does not.
        let mut observed = 0;
        for _ in 0..5 {
            observed += heard(&seen_by_observer).await;
            if observed > 0 {
                break;
            }
        }
        assert!(observed > 0, "the observer hears the drone's poses");
        assert_eq!(heard(&seen_by_stranger).await, 0, "another fleet hears nothing");

        // Commanding: the operator's query is answered; the observer's never reaches the drone,
        // addressed or through a wildcard.
        let ask = |bus: Bus, key: &'static str| async move {
            bus.raw_query(key, "uav_msgs/msg/MissionCommand", vec![0, 1, 0, 0], WAIT).await
        };
        let mut answered = Err(BusError::Closed(String::new()));
        for _ in 0..5 {
            answered = ask(ground.clone(), "uav/1/cmd").await;
            if answered.is_ok() {
                break;
            }
        }
        answered.expect("the operator's command is answered");
        let before = served.load(Ordering::Relaxed);
        let refused = ask(observer.clone(), "uav/1/cmd").await;
        assert!(matches!(refused, Err(BusError::Timeout { .. })), "the observer's command: {refused:?}");
        let wild = ask(observer.clone(), "uav/**").await;
        assert!(
            matches!(&wild, Err(BusError::Remote { reason, .. }) if reason.contains("wildcard")),
            "a wildcard query is refused with the reason: {wild:?}"
        );
        assert!(ask(stranger.clone(), "uav/1/cmd").await.is_err());
        assert_eq!(served.load(Ordering::Relaxed), before, "no command but the operator's reached the drone");

        // Steering: the observer's setpoints are dropped on arrival, the operator's pass.
        let steer = |bus: Bus| async move {
            let publisher =
                bus.raw_publisher("uav/1/fc/setpoint", Qos::Reliable, "uav_msgs/msg/Setpoint").await.unwrap();
            for _ in 0..20 {
                publisher.put(vec![0, 1, 0, 0]).await.unwrap();
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
        };
        steer(observer.clone()).await;
        assert_eq!(heard(&setpoints).await, 0, "the observer's setpoints reached the drone");
        steer(ground.clone()).await;
        assert!(heard(&setpoints).await > 0, "the operator's setpoints reach the drone");

        publishing.abort();
        // Closing is not under test (a session closing beside others may report an error).
        for bus in [drone, ground, observer, stranger] {
            let _ = bus.close().await;
        }
    });
    for dir in [ours, theirs] {
        std::fs::remove_dir_all(dir).unwrap();
    }
}
