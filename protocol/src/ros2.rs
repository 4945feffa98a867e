//! A ROS 2 face on Zenoh, as ROS 2's `rmw_zenoh` speaks it: a machine with
//! `RMW_IMPLEMENTATION=rmw_zenoh_cpp` sees one ROS 2 node whose publishers are our keys and whose
//! services answer through our own, with no bridge process and no ROS on this side.
//!
//! Each [`Topic`] forwards the samples of one of our keys to its rmw_zenoh data key with the
//! attachment rmw_zenoh puts on every sample. The bytes are the same CDR: ours already are ROS 2's
//! (a derived topic, such as `/tf` from the pose, is the one exception, and encodes a standard message
//! of its own). Liveliness tokens announce the node and each publisher and service, so `ros2 node
//! list`, `ros2 topic list` and `ros2 service list` show them. Zenoh carries a sample only to
//! matching subscribers: with no ROS 2 machine listening, forwarding costs this process a
//! local hand-over per sample and the network nothing.
//!
//! Text and bytes come from [`crate::rmw_zenoh`]; what a drone exposes is the drone's choice
//! (`uav_drone::nodes::ros2`).

use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::sync::atomic::{AtomicI64, Ordering};

use tokio::sync::watch;
use tokio::task::JoinSet;
use zenoh::Session;
use zenoh::bytes::ZBytes;
use zenoh::handlers::{FifoChannel, RingChannel, RingChannelHandler};
use zenoh::pubsub::Subscriber;
use zenoh::qos::CongestionControl;
use zenoh::query::Query;
use zenoh::sample::Sample;

use crate::bus::{Bus, BusError, zerr};
use crate::rmw_zenoh::{self, Attachment, Distro, EntityKind, NodeName, Qos};

/// Where and as what the face appears.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FaceConfig {
    /// ROS domain id (`ROS_DOMAIN_ID`).
    pub domain: u32,
    /// Hashes in keys (Jazzy and later) or none (Humble).
    pub distro: Distro,
    /// The node's namespace, `/uav1`.
    pub namespace: String,
    /// The node's name, `drone`.
    pub node: String,
}

/// Turns one of our samples into the CDR of the topic's standard type; `None` skips the sample.
pub type Derive = Arc<dyn Fn(&[u8]) -> Option<Vec<u8>> + Send + Sync>;

/// One of our keys, published as a ROS 2 topic.
#[derive(Clone)]
pub struct Topic {
    /// Our key, `uav/1/pose`.
    pub key: String,
    /// The ROS 2 name, `/uav1/pose`.
    pub name: String,
    /// Its ROS 2 type, `geometry_msgs/msg/PoseStamped`.
    pub type_name: &'static str,
    /// Its QoS as the token announces it (best effort also means dropped, not queued, under load).
    pub qos: Qos,
    /// `None`: our bytes as they are (our type is the ROS 2 type).
    pub derive: Option<Derive>,
}

/// What a service does with a request's CDR: the reply's CDR, or why there is none.
pub type Handler =
    Arc<dyn Fn(Vec<u8>) -> Pin<Box<dyn Future<Output = Result<Vec<u8>, String>> + Send>> + Send + Sync>;

/// A ROS 2 service the face answers.
#[derive(Clone)]
pub struct Service {
    /// The ROS 2 name, `/uav1/hold`.
    pub name: String,
    /// Its ROS 2 service type, `std_srvs/srv/Trigger`.
    pub type_name: &'static str,
    /// The answer.
    pub handler: Handler,
}

/// The keys and tokens the face declared, for tests and the closing log line.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Declared {
    /// Every liveliness token, the node's first.
    pub tokens: Vec<String>,
    /// Every data key, topics then services.
    pub keys: Vec<String>,
}

/// Runs the face on `bus` until `shutdown` turns true: declares the node, forwards `topics`,
/// answers `services`. Returns what it declared. A bus in memory has no Zenoh to face: an error.
pub async fn serve(
    bus: &Bus,
    config: &FaceConfig,
    topics: Vec<Topic>,
    services: Vec<Service>,
    mut shutdown: watch::Receiver<bool>,
) -> Result<Declared, BusError> {
    let Some(session) = bus.session() else {
        return Err(BusError::Zenoh {
            what: "start the ROS 2 face",
            key: String::new(),
            reason: "the bus is in memory".into(),
        });
    };
    let node = NodeName {
        domain: config.domain,
        zid: session.zid().to_string(),
        node_id: 0,
        namespace: config.namespace.clone(),
        name: config.node.clone(),
    };
    let mut declared = Declared::default();
    let mut held = vec![declare_token(session, node.token()).await?];
    declared.tokens.push(node.token());
    let mut tasks = JoinSet::new();
    let (topic_count, service_count) = (topics.len(), services.len());
    // Each entity's number in the node, its type's hash slot and its token.
    let mut entity_id = 0;
    let mut announce = |kind, name: &str, type_name, qos| {
        entity_id += 1;
        let slot = hash_slot(config.distro, type_name)?;
        let token = node.entity_token(entity_id, kind, name, type_name, &slot, qos);
        Ok::<_, BusError>((slot, token))
    };
    for topic in topics {
        let (slot, token) = announce(EntityKind::Publisher, &topic.name, topic.type_name, topic.qos)?;
        let key = rmw_zenoh::data_key(config.domain, &topic.name, topic.type_name, &slot);
        let forward = Forward::declare(session, &topic, &key, rmw_zenoh::gid(&token)).await?;
        held.push(declare_token(session, token.clone()).await?);
        declared.tokens.push(token);
        declared.keys.push(key);
        tasks.spawn(forward.run(shutdown.clone()));
    }
    for service in services {
        let (_, token) = announce(EntityKind::ServiceServer, &service.name, service.type_name, Qos::DEFAULT)?;
        // Any hash: a Humble client writes none, Jazzy's its own, and the type is in the key anyway.
        let key = rmw_zenoh::data_key(config.domain, &service.name, service.type_name, "*");
        let queryable = session
            .declare_queryable(key.clone())
            .complete(true)
            .with(FifoChannel::new(16))
            .await
            .map_err(|e| zerr("declare queryable", &key, e))?;
        held.push(declare_token(session, token.clone()).await?);
        declared.tokens.push(token);
        declared.keys.push(key);
        let handler = service.handler.clone();
        let mut stop = shutdown.clone();
        tasks.spawn(async move {
            loop {
                tokio::select! {
                    query = queryable.recv_async() => match query {
                        Ok(query) => answer(&query, &handler).await,
                        Err(_) => break,
                    },
                    () = stopped(&mut stop) => break,
                }
            }
        });
    }
    tracing::info!(
        "ROS 2 face: node {}/{} in domain {} ({:?}), {} topics, {} services",
        config.namespace,
        config.node,
        config.domain,
        config.distro,
        topic_count,
        service_count
    );
    stopped(&mut shutdown).await;
    while tasks.join_next().await.is_some() {}
    drop(held);
    Ok(declared)
}

/// Resolves when `shutdown` turns true (or its sender is gone).
async fn stopped(shutdown: &mut watch::Receiver<bool>) {
    let _ = shutdown.wait_for(|s| *s).await;
}

fn hash_slot(distro: Distro, type_name: &str) -> Result<String, BusError> {
    distro.hash_slot(type_name).map_err(|e| BusError::Zenoh {
        what: "hash a ROS 2 type",
        key: type_name.to_string(),
        reason: e.to_string(),
    })
}

async fn declare_token(
    session: &Session,
    token: String,
) -> Result<zenoh::liveliness::LivelinessToken, BusError> {
    session.liveliness().declare_token(token.clone()).await.map_err(|e| zerr("declare liveliness", &token, e))
}

/// rmw_zenoh stamps what it sends with the wall clock, whatever time the node runs on.
fn now_unix_ns() -> i64 {
    i64::try_from(crate::clock::Clock::real().now_ns()).unwrap_or(i64::MAX)
}

/// One topic's forwarding: our subscriber, the rmw_zenoh publisher, the sender's count.
struct Forward {
    subscriber: Incoming,
    publisher: zenoh::pubsub::Publisher<'static>,
    derive: Option<Derive>,
    gid: [u8; 16],
    sequence: AtomicI64,
}

/// What a topic's subscriber holds when the forwarding falls behind: the newest samples, never a
/// wait (a full FIFO would block the drone's own publisher, which hands its samples over in its put).
type Incoming = Subscriber<RingChannelHandler<Sample>>;

/// Samples held per topic: a few of the high-rate state, a deep window of the reliable ones (a burst
/// of detections or captures passes whole).
fn ring_depth(qos: Qos) -> usize {
    if qos.reliable { 64 } else { 2 }
}

impl Forward {
    async fn declare(session: &Session, topic: &Topic, key: &str, gid: [u8; 16]) -> Result<Self, BusError> {
        let subscriber: Incoming = session
            .declare_subscriber(topic.key.clone())
            .with(RingChannel::new(ring_depth(topic.qos)))
            .await
            .map_err(|e| zerr("subscribe", &topic.key, e))?;
        // Reliable on the wire (Zenoh retransmits), but a congested ROS 2 link drops samples rather
        // than making the forwarding, and through it the drone, wait on a viewer.
        let publisher = session
            .declare_publisher(key.to_string())
            .congestion_control(CongestionControl::Drop)
            .express(!topic.qos.reliable)
            .await
            .map_err(|e| zerr("declare publisher", key, e))?;
        Ok(Self { subscriber, publisher, derive: topic.derive.clone(), gid, sequence: AtomicI64::new(0) })
    }

    async fn run(self, mut shutdown: watch::Receiver<bool>) {
        loop {
            let sample = tokio::select! {
                sample = self.subscriber.recv_async() => match sample {
                    Ok(sample) => sample,
                    Err(_) => break,
                },
                () = stopped(&mut shutdown) => break,
            };
            let payload = match &self.derive {
                None => sample.payload().clone(),
                Some(derive) => match derive(&sample.payload().to_bytes()) {
                    Some(bytes) => ZBytes::from(bytes),
                    None => continue,
                },
            };
            let sequence = self.sequence.fetch_add(1, Ordering::Relaxed) + 1;
            let attachment = Attachment { sequence, source_timestamp_ns: now_unix_ns(), gid: self.gid };
            if let Err(e) = self.publisher.put(payload).attachment(attachment.encode().to_vec()).await {
                tracing::debug!("ROS 2 face: {}: {e}", self.publisher.key_expr());
            }
        }
    }
}

/// Answers one request; a request without rmw_zenoh's attachment has no id to answer under.
async fn answer(query: &Query, handler: &Handler) {
    // Access control judges a query by its key expression: a command is addressed to its key.
    if crate::bus::is_wild(query.key_expr().as_str()) {
        crate::bus::note_malformed(query.key_expr().as_str(), &"a wildcard query names no service");
        return reply_err(query, "a wildcard query names no service").await;
    }
    let request = match query.attachment().map(|a| Attachment::decode(&a.to_bytes())) {
        Some(Ok(request)) => request,
        Some(Err(e)) => return reply_err(query, &e.to_string()).await,
        None => return reply_err(query, "no rmw_zenoh attachment: the request has no id").await,
    };
    let payload = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
    match handler(payload).await {
        // rmw_zenoh's reply carries the request's sequence and client GID back.
        Ok(bytes) => {
            let attachment = Attachment { source_timestamp_ns: now_unix_ns(), ..request };
            if let Err(e) =
                query.reply(query.key_expr().clone(), bytes).attachment(attachment.encode().to_vec()).await
            {
                tracing::warn!("ROS 2 face: reply on {}: {e}", query.key_expr());
            }
        }
        Err(reason) => reply_err(query, &reason).await,
    }
}

async fn reply_err(query: &Query, reason: &str) {
    tracing::warn!("ROS 2 face: {}: {reason}", query.key_expr());
    if let Err(e) = query.reply_err(reason.to_string()).await {
        tracing::debug!("ROS 2 face: {}: {e}", query.key_expr());
    }
}
