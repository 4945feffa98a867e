//! The ROS 2 face over real Zenoh sessions, as a Humble rmw_zenoh peer would meet it: keys without
//! type hashes, attachments that count up under the token's GID, a service that answers whatever
//! hash a client writes and refuses a request that carries no id.

use std::sync::Arc;
use std::time::Duration;

use tokio::sync::watch;
use tokio::time::timeout;
use uav_protocol::keys::{self, Id};
use uav_protocol::msg::{Header, Message, PoseStamped};
use uav_protocol::rmw_zenoh::{Attachment, Distro, Qos, gid};
use uav_protocol::ros2::{FaceConfig, Handler, Service, Topic, serve};
use uav_protocol::testing::loopback_pair;
use uav_protocol::{codec, msg};
use zenoh::Wait;

use crate::TIMEOUT;

const POSE_KEY: &str = "3/uav7/pose/geometry_msgs::msg::dds_::PoseStamped_/TypeHashNotSupported";
const ECHO_KEY: &str = "3/uav7/echo/std_srvs::srv::dds_::Trigger_/TypeHashNotSupported";

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_humble_face_sends_without_hashes_and_answers_any_client() {
    let (drone, peer, _) = loopback_pair().await.unwrap();
    let config =
        FaceConfig { domain: 3, distro: Distro::Humble, namespace: "/uav7".into(), node: "drone".into() };
    let topics = vec![Topic {
        key: "uav/7/pose".into(),
        name: "/uav7/pose".into(),
        type_name: PoseStamped::TYPE_NAME,
        qos: Qos::SENSOR_DATA,
        derive: None,
    }];
    let echo: Handler = Arc::new(|request| Box::pin(async move { Ok(request) }));
    let services =
        vec![Service { name: "/uav7/echo".into(), type_name: "std_srvs/srv/Trigger", handler: echo }];
    let (stop, stopped) = watch::channel(false);
    let face = {
        let drone = drone.clone();
        tokio::spawn(async move { serve(&drone, &config, topics, services, stopped).await })
    };
    let session = peer.session().unwrap();
    // The graph as the peer sees it: the node, its publisher and its service.
    let mut tokens = Vec::new();
    for _ in 0..50 {
        let replies = session.liveliness().get("@ros2_lv/3/**").await.unwrap();
        tokens = Vec::new();
        while let Ok(reply) = replies.recv_async().await {
            tokens.push(reply.result().unwrap().key_expr().as_str().to_string());
        }
        if tokens.len() == 3 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    tokens.sort();
    let zid = drone.session().unwrap().zid().to_string();
    assert_eq!(
        tokens,
        [
            format!("@ros2_lv/3/{zid}/0/0/NN/%/%uav7/drone"),
            format!(
                "@ros2_lv/3/{zid}/0/1/MP/%/%uav7/drone/%uav7%pose/geometry_msgs::msg::dds_::PoseStamped_/TypeHashNotSupported/2::,5:,:,:,,"
            ),
            format!(
                "@ros2_lv/3/{zid}/0/2/SS/%/%uav7/drone/%uav7%echo/std_srvs::srv::dds_::Trigger_/TypeHashNotSupported/::,10:,:,:,,"
            ),
        ]
    );

    // Samples: our CDR unchanged, the attachment counting up under the publisher's GID.
    let sub = session.declare_subscriber(POSE_KEY).await.unwrap();
    let mut publisher = drone.publisher(&keys::pose(&Id::new("7").unwrap())).await.unwrap();
    let pose = PoseStamped { header: Header::new(42, "world"), ..PoseStamped::default() };
    let mut heard = Vec::new();
    for _ in 0..50 {
        publisher.put(&pose).await.unwrap();
        if let Ok(Ok(sample)) = timeout(Duration::from_millis(100), sub.recv_async()).await {
            heard.push(sample);
            if heard.len() == 2 {
                break;
            }
        }
    }
    assert_eq!(heard.len(), 2, "the peer heard the face");
    let attachments: Vec<Attachment> =
        heard.iter().map(|s| Attachment::decode(&s.attachment().unwrap().to_bytes()).unwrap()).collect();
    assert_eq!(heard[0].payload().to_bytes().as_ref(), codec::encode(&pose).unwrap().as_slice());
    assert_eq!(attachments[0].gid, gid(&tokens[1]));
    assert!(attachments[1].sequence > attachments[0].sequence, "{attachments:?}");

    // A request with rmw_zenoh's attachment is answered under the same id; one without is refused.
    let request = codec::encode(&msg::TriggerRequest::default()).unwrap();
    let id = Attachment { sequence: 5, source_timestamp_ns: 1, gid: [9; 16] };
    let replies =
        session.get(ECHO_KEY).payload(request.clone()).attachment(id.encode().to_vec()).wait().unwrap();
    let reply = timeout(TIMEOUT, replies.recv_async()).await.unwrap().unwrap();
    let sample = reply.result().unwrap();
    assert_eq!(sample.payload().to_bytes().as_ref(), request.as_slice());
    let back = Attachment::decode(&sample.attachment().unwrap().to_bytes()).unwrap();
    assert_eq!((back.sequence, back.gid), (5, [9; 16]));
    let replies = session.get(ECHO_KEY).payload(request).wait().unwrap();
    let reply = timeout(TIMEOUT, replies.recv_async()).await.unwrap().unwrap();
    let err = reply.result().unwrap_err();
    assert!(String::from_utf8_lossy(&err.payload().to_bytes()).contains("no rmw_zenoh attachment"));

    stop.send(true).unwrap();
    let declared = timeout(TIMEOUT, face).await.unwrap().unwrap().unwrap();
    assert_eq!(declared.keys, [POSE_KEY, "3/uav7/echo/std_srvs::srv::dds_::Trigger_/*"]);
}
