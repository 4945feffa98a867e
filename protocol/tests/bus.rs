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
        match b.query::<_, MissionCommandAck>(&key, &cmd, TIMEOUT).await {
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
    let err = b.query::<_, MissionCommandAck>(&keys::cmd(&id("9")), &cmd, Duration::from_millis(300)).await;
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
