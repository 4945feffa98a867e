use std::time::Duration;

use tokio::time::timeout;
use uav_protocol::bus::{BusError, Liveliness};
use uav_protocol::keys::{self, Id, Key};
use uav_protocol::msg::{
    CommandKind, FcState, Header, MissionCommand, MissionCommandAck, MissionPhase, PoseStamped,
};
use uav_protocol::testing::loopback_pair;

use crate::TIMEOUT;

fn id(s: &str) -> Id {
    Id::new(s).unwrap()
}

/// Publishes a probe pose on `uav/1/pose` from `a` until `sub` hears one: a subscription reaches the
/// other session asynchronously (slower on a loaded machine), and samples sent before are lost.
async fn until_heard(a: &uav_protocol::Bus, sub: &uav_protocol::bus::Subscriber<PoseStamped>) {
    let mut probe = a.publisher(&keys::pose(&id("1"))).await.unwrap();
    for _ in 0..50 {
        probe.put(&PoseStamped::default()).await.unwrap();
        if timeout(Duration::from_millis(100), sub.recv()).await.is_ok() {
            // Drain probes still in flight.
            while timeout(Duration::from_millis(100), sub.recv()).await.is_ok() {}
            return;
        }
    }
    panic!("the subscription never reached the other session");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn typed_pub_sub_across_sessions_and_drones() {
    let (a, b, _) = timeout(TIMEOUT, loopback_pair()).await.unwrap().unwrap();
    let all = b.subscriber(&Key::<PoseStamped>::all(&keys::POSE)).await.unwrap();
    until_heard(&a, &all).await;
    for drone in ["1", "2"] {
        let mut publisher = a.publisher(&keys::pose(&id(drone))).await.unwrap();
        let msg = PoseStamped { header: Header::new(7, drone), ..PoseStamped::default() };
        publisher.put(&msg).await.unwrap();
        let got = timeout(TIMEOUT, all.recv()).await.unwrap().unwrap();
        assert_eq!(got.key, format!("uav/{drone}/pose"));
        assert_eq!(got.msg, msg);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn wrong_type_is_reported_not_misdecoded() {
    let (a, b, _) = timeout(TIMEOUT, loopback_pair()).await.unwrap().unwrap();
    let sub = b.subscriber(&keys::pose(&id("1"))).await.unwrap();
    until_heard(&a, &sub).await;
    // A raw publisher announcing FcState on the pose key.
    let raw = a.raw_publisher("uav/1/pose", keys::Qos::Reliable, "uav_msgs/msg/FcState").await.unwrap();
    raw.put(uav_protocol::codec::encode(&FcState::default()).unwrap()).await.unwrap();
    match timeout(TIMEOUT, sub.recv()).await.unwrap() {
        Err(BusError::WrongType { expected, found, .. }) => {
            assert_eq!(expected, "geometry_msgs/msg/PoseStamped");
            assert_eq!(found, "uav_msgs/msg/FcState");
        }
        other => panic!("expected WrongType, got {other:?}"),
    }
    // Garbage with the right type name is a codec error, and the subscriber keeps working.
    let raw =
        a.raw_publisher("uav/1/pose", keys::Qos::Reliable, "geometry_msgs/msg/PoseStamped").await.unwrap();
    raw.put(vec![0, 1, 0, 0, 1]).await.unwrap();
    assert!(matches!(timeout(TIMEOUT, sub.recv()).await.unwrap(), Err(BusError::Codec { .. })));
    raw.put(uav_protocol::codec::encode(&PoseStamped::default()).unwrap()).await.unwrap();
    assert!(timeout(TIMEOUT, sub.recv()).await.unwrap().is_ok());
    // A 300 KiB pose: our publishers refuse to send one; a hostile peer's is refused unread.
    let big = vec![0u8; 300 << 10];
    assert!(matches!(raw.put(big.clone()).await, Err(BusError::TooLarge { .. })));
    let encoding = uav_protocol::bus::encoding_for(<PoseStamped as uav_protocol::Message>::TYPE_NAME);
    a.session().unwrap().put("uav/1/pose", big).encoding(encoding).await.unwrap();
    match timeout(TIMEOUT, sub.recv()).await.unwrap() {
        Err(BusError::TooLarge { bytes, limit, .. }) => assert_eq!((bytes, limit), (300 << 10, 256 << 10)),
        other => panic!("expected TooLarge, got {other:?}"),
    }
    raw.put(uav_protocol::codec::encode(&PoseStamped::default()).unwrap()).await.unwrap();
    assert!(timeout(TIMEOUT, sub.recv()).await.unwrap().is_ok());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn request_reply_and_timeouts() {
    let (a, b, _) = timeout(TIMEOUT, loopback_pair()).await.unwrap().unwrap();
    let key = keys::cmd(&id("1"));
    let queryable = a.queryable(&key).await.unwrap();
    let server = tokio::spawn(async move {
        let (cmd, request) = queryable.recv().await.unwrap();
        let ack = MissionCommandAck {
            header: Header::default(),
            sequence: cmd.sequence,
            command: cmd.command,
            accepted: true,
            reason: "ok".into(),
            phase: MissionPhase::TakingOff,
        };
        request.reply(&ack).await.unwrap();
    });
    let cmd = MissionCommand {
        header: Header::default(),
        command: CommandKind::Start,
        mission: String::new(),
        issuer: "g".into(),
        sequence: 42,
    };
    // The queryable's declaration reaches the other session asynchronously (slower on a loaded
    // machine); until it has, a query finds no server. A bounded retry waits for it.
    let mut answer = None;
    for _ in 0..50 {
        match b.query(&key, &cmd, TIMEOUT).await {
            Ok(ack) => {
                answer = Some(ack);
                break;
            }
            Err(_) => tokio::time::sleep(Duration::from_millis(100)).await,
        }
    }
    let ack = answer.expect("the service answered within 5 s");
    assert_eq!((ack.sequence, ack.accepted), (42, true));
    timeout(TIMEOUT, server).await.unwrap().unwrap();
    // Nobody serves drone 9: a timeout error, not a hang.
    let err = b.query(&keys::cmd(&id("9")), &cmd, Duration::from_millis(300)).await;
    assert!(matches!(err, Err(BusError::Timeout { .. })), "{err:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn liveliness_shows_drones_coming_and_going() {
    let (a, b, _) = timeout(TIMEOUT, loopback_pair()).await.unwrap().unwrap();
    let pattern = Key::all(&keys::DRONE_ALIVE);
    let events = b.liveliness_events(&pattern).await.unwrap();
    let token = a.liveliness_token(&keys::drone_alive(&id("3"))).await.unwrap();
    assert_eq!(timeout(TIMEOUT, events.recv()).await.unwrap().unwrap(), Liveliness::Alive(id("3")));
    assert_eq!(b.alive(&pattern, Duration::from_secs(2)).await.unwrap(), vec![id("3")]);
    token.undeclare().await.unwrap();
    assert_eq!(timeout(TIMEOUT, events.recv()).await.unwrap().unwrap(), Liveliness::Gone(id("3")));
}

/// The in-memory bus keeps the Zenoh bus's contract: typed samples in order, latest-wins rings,
/// services with replies, errors and timeouts, liveliness with history.
#[tokio::test(flavor = "current_thread", start_paused = true)]
async fn the_memory_bus_behaves_as_the_zenoh_bus() {
    let bus = uav_protocol::Bus::in_memory();
    let other = bus.clone();
    let (d1, d2) = (id("1"), id("2"));
    // Reliable: every sample, in order; a wildcard subscriber sees both drones.
    let status = other.subscriber(&keys::mission_status(&d1)).await.unwrap();
    let all = other.raw_subscriber("uav/*/mission/status", keys::Qos::Reliable).await.unwrap();
    let mut pub1 = bus.publisher(&keys::mission_status(&d1)).await.unwrap();
    let mut pub2 = bus.publisher(&keys::mission_status(&d2)).await.unwrap();
    for k in 0..10u32 {
        let msg = uav_protocol::msg::MissionStatus { exploration_points_reached: k, ..Default::default() };
        pub1.put(&msg).await.unwrap();
    }
    pub2.put(&uav_protocol::msg::MissionStatus::default()).await.unwrap();
    for k in 0..10u32 {
        assert_eq!(status.recv().await.unwrap().msg.exploration_points_reached, k);
    }
    assert_eq!(status.try_recv().unwrap(), None);
    let keys_seen: Vec<String> = std::iter::from_fn(|| all.try_recv().unwrap()).map(|e| e.key).collect();
    assert_eq!(keys_seen.len(), 11);
    assert_eq!(keys_seen.last().unwrap(), "uav/2/mission/status");
    // Latest-wins: a slow reader finds the newest few.
    let poses = other.subscriber(&keys::pose(&d1)).await.unwrap();
    let mut pose_pub = bus.publisher(&keys::pose(&d1)).await.unwrap();
    for k in 0..20u64 {
        let mut p = PoseStamped::default();
        p.header.stamp = uav_protocol::msg::Time::from_ns(k);
        pose_pub.put(&p).await.unwrap();
    }
    let stamps: Vec<u64> =
        std::iter::from_fn(|| poses.try_recv().unwrap()).map(|r| r.msg.header.stamp.as_ns()).collect();
    assert_eq!(stamps, vec![16, 17, 18, 19]);
    // A service: a reply, an error, and a timeout when nobody answers.
    let service = other.queryable(&keys::cmd(&d1)).await.unwrap();
    let server = tokio::spawn(async move {
        for accept in [true, false] {
            let (cmd, request) = service.recv().await.unwrap();
            if accept {
                let ack = MissionCommandAck {
                    header: Header::default(),
                    sequence: cmd.sequence,
                    command: cmd.command,
                    accepted: true,
                    reason: String::new(),
                    phase: MissionPhase::Idle,
                };
                request.reply(&ack).await.unwrap();
            } else {
                request.reply_err("refused").await.unwrap();
            }
        }
    });
    let cmd = MissionCommand {
        header: Header::default(),
        command: CommandKind::Start,
        mission: String::new(),
        issuer: "g".into(),
        sequence: 7,
    };
    let ack: MissionCommandAck = bus.query(&keys::cmd(&d1), &cmd, Duration::from_secs(1)).await.unwrap();
    assert_eq!((ack.sequence, ack.accepted), (7, true));
    let err = bus.query(&keys::cmd(&d1), &cmd, Duration::from_secs(1)).await;
    assert!(matches!(&err, Err(BusError::Remote { reason, .. }) if reason == "refused"), "{err:?}");
    server.await.unwrap();
    let err = bus.query(&keys::cmd(&d2), &cmd, Duration::from_millis(300)).await;
    assert!(matches!(err, Err(BusError::Timeout { .. })), "{err:?}");
    // Liveliness: present tokens first, then changes.
    let pattern = Key::all(&keys::DRONE_ALIVE);
    let t1 = bus.liveliness_token(&keys::drone_alive(&d1)).await.unwrap();
    let events = other.liveliness_events(&pattern).await.unwrap();
    assert_eq!(events.recv().await.unwrap(), Liveliness::Alive(d1.clone()));
    let t2 = bus.liveliness_token(&keys::drone_alive(&d2)).await.unwrap();
    assert_eq!(events.recv().await.unwrap(), Liveliness::Alive(d2.clone()));
    assert_eq!(other.alive(&pattern, Duration::from_secs(1)).await.unwrap(), vec![d1.clone(), d2]);
    drop(t2);
    assert_eq!(events.recv().await.unwrap(), Liveliness::Gone(id("2")));
    t1.undeclare().await.unwrap();
    assert_eq!(events.recv().await.unwrap(), Liveliness::Gone(d1));
}
