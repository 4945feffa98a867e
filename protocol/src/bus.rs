//! A typed bus over Zenoh: publishers, subscribers, request/reply and liveliness, all keyed by
//! [`Key<T>`](crate::keys::Key) so the message type is fixed at compile time.
//!
//! Every sample's encoding is `application/cdr;<ROS 2 type name>`. A subscriber checks it before
//! decoding, so a sample of the wrong type is reported as such instead of being misread.

use std::time::Duration;

use zenoh::Session;
use zenoh::bytes::Encoding;
use zenoh::handlers::{FifoChannelHandler, RingChannel, RingChannelHandler};
use zenoh::qos::{CongestionControl, Priority};
use zenoh::query::{ConsolidationMode, Query, QueryTarget};
use zenoh::sample::{Sample, SampleKind};

mod memory;

use std::sync::Arc;

use crate::codec::{self, CodecError};
use crate::keys::{Alive, Id, Key, Qos, ServiceKey};
use crate::msg::Message;

/// Samples kept per latest-wins subscriber: a few, so a slow reader sees the newest.
const LATEST_DEPTH: usize = 4;
/// Samples queued per reliable subscriber before the network is back-pressured.
const RELIABLE_DEPTH: usize = 1024;

/// A bus failure, with the key it happened on.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// Zenoh refused an operation.
    #[error("zenoh: {what} `{key}`: {reason}")]
    Zenoh {
        /// Operation.
        what: &'static str,
        /// Key expression.
        key: String,
        /// Zenoh's message.
        reason: String,
    },
    /// A sample's payload did not decode.
    #[error("on `{key}`: {source}")]
    Codec {
        /// Key of the sample.
        key: String,
        /// Decoder error.
        source: CodecError,
    },
    /// A sample announced a different type than the subscriber expects.
    #[error("on `{key}`: expected {expected}, got a sample of type `{found}`")]
    WrongType {
        /// Key of the sample.
        key: String,
        /// Subscriber's type.
        expected: &'static str,
        /// Type named in the sample's encoding.
        found: String,
    },
    /// No reply within the timeout.
    #[error("no reply on `{key}` within {timeout_ms} ms")]
    Timeout {
        /// Queried key.
        key: String,
        /// Timeout used.
        timeout_ms: u64,
    },
    /// The remote side answered with an error.
    #[error("`{key}` answered with an error: {reason}")]
    Remote {
        /// Queried key.
        key: String,
        /// Error text.
        reason: String,
    },
    /// A message larger than its key allows (`keys::Size`): refused before it is sent or decoded.
    #[error("on `{key}`: {bytes} bytes, more than the key's limit of {limit}")]
    TooLarge {
        /// Key of the message.
        key: String,
        /// Its size.
        bytes: usize,
        /// The key's limit (`keys::max_bytes`).
        limit: usize,
    },
    /// The session or channel closed.
    #[error("bus closed while waiting on `{0}`")]
    Closed(String),
}

pub(crate) fn zerr(what: &'static str, key: &str, e: impl std::fmt::Display) -> BusError {
    BusError::Zenoh { what, key: key.to_string(), reason: e.to_string() }
}

/// The encoding a message of type `type_name` travels with.
pub fn encoding_for(type_name: &str) -> Encoding {
    Encoding::APPLICATION_CDR.with_schema(type_name.to_string())
}

/// The type name carried in a sample's encoding; for an encoding that is not CDR, its whole text
/// (so a mismatch report shows what arrived).
pub fn type_name_of(encoding: &Encoding) -> String {
    let text = encoding.to_string();
    match text.strip_prefix("application/cdr;") {
        Some(type_name) => type_name.to_string(),
        None => text,
    }
}

/// Whether `bytes` of payload fit the limit of `key` (`keys::max_bytes`): checked by every sender and
/// before every decode.
pub fn check_size(key: &str, bytes: usize) -> Result<(), BusError> {
    // Within the smallest limit every key fits: no need to look the key up (every message passes
    // here on send and on decode).
    if bytes <= crate::keys::Size::Small.max_bytes() {
        return Ok(());
    }
    let limit = crate::keys::max_bytes(key);
    if bytes > limit {
        return Err(BusError::TooLarge { key: key.to_string(), bytes, limit });
    }
    Ok(())
}

/// A received sample, decoded lazily: the key, the type it announced, and its bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Envelope {
    /// Concrete key the sample arrived on.
    pub key: String,
    /// Type name from the sample's encoding.
    pub type_name: String,
    /// CDR payload with encapsulation header.
    pub payload: Vec<u8>,
}

impl Envelope {
    /// Encodes `msg` for `key`.
    pub fn encode<T: Message>(key: &str, msg: &T) -> Result<Self, BusError> {
        let payload = codec::encode(msg).map_err(|source| BusError::Codec { key: key.into(), source })?;
        let envelope = Self { key: key.to_string(), type_name: T::TYPE_NAME.to_string(), payload };
        check_size(key, envelope.payload.len())?;
        Ok(envelope)
    }

    /// Decodes the payload as `T`, checking its size against the key's limit and the announced
    /// type first.
    pub fn decode<T: Message>(&self) -> Result<T, BusError> {
        check_size(&self.key, self.payload.len())?;
        if self.type_name != T::TYPE_NAME {
            return Err(BusError::WrongType {
                key: self.key.clone(),
                expected: T::TYPE_NAME,
                found: self.type_name.clone(),
            });
        }
        codec::decode(&self.payload).map_err(|source| BusError::Codec { key: self.key.clone(), source })
    }

    fn from_sample(sample: &Sample) -> Self {
        Self {
            key: sample.key_expr().as_str().to_string(),
            type_name: type_name_of(sample.encoding()),
            payload: sample.payload().to_bytes().into_owned(),
        }
    }
}

/// An open Zenoh session with typed helpers, or the same bus in memory for one process.
///
/// A publisher and a subscriber on one drone's pose, in memory (`Bus::open` with a Zenoh
/// configuration gives the same over the network):
///
/// ```
/// use uav_protocol::msg::{Header, Pose, PoseStamped};
/// use uav_protocol::{Bus, Id, keys};
///
/// # #[tokio::main(flavor = "current_thread")]
/// # async fn main() -> Result<(), uav_protocol::BusError> {
/// let bus = Bus::in_memory();
/// let id = Id::new("1").expect("a valid drone id");
/// let poses = bus.subscriber(&keys::pose(&id)).await?;
/// let mut publisher = bus.publisher(&keys::pose(&id)).await?;
/// let here = Pose::new(nalgebra::Vector3::new(1.0, 2.0, 1.5), nalgebra::UnitQuaternion::identity());
/// publisher.put(&PoseStamped { header: Header::new(5, "world"), pose: here.clone() }).await?;
/// let got = poses.recv().await?;
/// assert_eq!((got.key.as_str(), got.msg.pose), ("uav/1/pose", here));
/// # Ok(())
/// # }
/// ```
#[derive(Clone)]
pub struct Bus {
    inner: BusInner,
}

#[derive(Clone)]
enum BusInner {
    Zenoh(Session),
    Memory(Arc<memory::Network>),
}

impl Bus {
    /// Opens a session with `config`.
    pub async fn open(config: zenoh::Config) -> Result<Self, BusError> {
        let session = zenoh::open(config).await.map_err(|e| zerr("open session", "", e))?;
        Ok(Self { inner: BusInner::Zenoh(session) })
    }

    /// A bus that lives in this process only (`bus/memory.rs`): every clone shares it. Delivery
    /// order is fixed, so a single-threaded host on simulated time repeats exactly.
    pub fn in_memory() -> Self {
        Self { inner: BusInner::Memory(Arc::default()) }
    }

    /// The underlying Zenoh session, for what the typed layer does not cover (none in memory).
    pub fn session(&self) -> Option<&Session> {
        match &self.inner {
            BusInner::Zenoh(s) => Some(s),
            BusInner::Memory(_) => None,
        }
    }

    /// Closes the session, undeclaring everything.
    pub async fn close(&self) -> Result<(), BusError> {
        match &self.inner {
            BusInner::Zenoh(s) => s.close().await.map_err(|e| zerr("close session", "", e)),
            BusInner::Memory(_) => Ok(()),
        }
    }

    /// Declares a publisher with the key's QoS.
    pub async fn publisher<T: Message>(&self, key: &Key<T>) -> Result<Publisher<T>, BusError> {
        let raw = self.raw_publisher(key.as_str(), key.spec().qos, T::TYPE_NAME).await?;
        Ok(Publisher { raw, size_hint: 64, _type: std::marker::PhantomData })
    }

    /// Declares an untyped publisher for `key` (used by node hosts and replay).
    pub async fn raw_publisher(
        &self,
        key: &str,
        qos: Qos,
        type_name: &str,
    ) -> Result<RawPublisher, BusError> {
        let session = match &self.inner {
            BusInner::Zenoh(s) => s,
            BusInner::Memory(net) => {
                let inner = PublisherInner::Memory(net.clone(), type_name.to_string());
                return Ok(RawPublisher { inner, key: key.to_string() });
            }
        };
        let (congestion, priority, express) = match qos {
            Qos::LatestWins => (CongestionControl::Drop, Priority::DataHigh, true),
            Qos::Reliable => (CongestionControl::Block, Priority::Data, false),
        };
        let inner = session
            .declare_publisher(key.to_string())
            .encoding(encoding_for(type_name))
            .congestion_control(congestion)
            .priority(priority)
            .express(express)
            .await
            .map_err(|e| zerr("declare publisher", key, e))?;
        Ok(RawPublisher { inner: PublisherInner::Zenoh(inner), key: key.to_string() })
    }

    /// Declares a subscriber with the key's QoS: a short ring for latest-wins keys, a deep queue
    /// for reliable ones.
    pub async fn subscriber<T: Message>(&self, key: &Key<T>) -> Result<Subscriber<T>, BusError> {
        let raw = self.raw_subscriber(key.as_str(), key.spec().qos).await?;
        Ok(Subscriber { raw, _type: std::marker::PhantomData })
    }

    /// Declares an untyped subscriber (used by node hosts and the recorder).
    pub async fn raw_subscriber(&self, key: &str, qos: Qos) -> Result<RawSubscriber, BusError> {
        let session = match &self.inner {
            BusInner::Zenoh(s) => s,
            BusInner::Memory(net) => {
                let inner = RawSubscriberInner::Memory(net.subscribe(key, qos)?);
                return Ok(RawSubscriber { inner, key: key.to_string() });
            }
        };
        let builder = session.declare_subscriber(key.to_string());
        let inner = match qos {
            // Zenoh's ring keeps the newest samples and drops the oldest when the reader lags.
            Qos::LatestWins => RawSubscriberInner::Ring(
                builder.with(RingChannel::new(LATEST_DEPTH)).await.map_err(|e| zerr("subscribe", key, e))?,
            ),
            Qos::Reliable => RawSubscriberInner::Fifo(
                builder
                    .with(zenoh::handlers::FifoChannel::new(RELIABLE_DEPTH))
                    .await
                    .map_err(|e| zerr("subscribe", key, e))?,
            ),
        };
        Ok(RawSubscriber { inner, key: key.to_string() })
    }

    /// Declares a queryable answering requests of type `Req` on `key`.
    pub async fn queryable<Req: Message, Rep: Message>(
        &self,
        service: &ServiceKey<Req, Rep>,
    ) -> Result<Queryable<Req, Rep>, BusError> {
        let raw = self.raw_queryable(service.as_str()).await?;
        Ok(Queryable { raw, _type: std::marker::PhantomData })
    }

    /// Declares an untyped queryable.
    pub async fn raw_queryable(&self, key: &str) -> Result<RawQueryable, BusError> {
        let inner = match &self.inner {
            BusInner::Memory(net) => QueryableInner::Memory(net.serve(key)?),
            BusInner::Zenoh(session) => QueryableInner::Zenoh(
                session
                    .declare_queryable(key.to_string())
                    .with(zenoh::handlers::FifoChannel::new(RELIABLE_DEPTH))
                    .await
                    .map_err(|e| zerr("declare queryable", key, e))?,
            ),
        };
        Ok(RawQueryable { inner, key: key.to_string() })
    }

    /// Sends `request` to the queryable on `key` and waits for the first reply of type `Rep`.
    pub async fn query<Req: Message, Rep: Message>(
        &self,
        service: &ServiceKey<Req, Rep>,
        request: &Req,
        timeout: Duration,
    ) -> Result<Rep, BusError> {
        let key = service.as_str();
        let payload = codec::encode(request).map_err(|source| BusError::Codec { key: key.into(), source })?;
        check_size(key, payload.len())?;
        let envelope = self.raw_query(key, Req::TYPE_NAME, payload, timeout).await?;
        envelope.decode()
    }

    /// Untyped request/reply: the first successful reply, or the remote error.
    pub async fn raw_query(
        &self,
        key: &str,
        type_name: &str,
        payload: Vec<u8>,
        timeout: Duration,
    ) -> Result<Envelope, BusError> {
        let session = match &self.inner {
            BusInner::Zenoh(s) => s,
            BusInner::Memory(net) => {
                let envelope = Envelope { key: key.to_string(), type_name: type_name.to_string(), payload };
                return net.query(envelope, timeout).await;
            }
        };
        let replies = session
            .get(key.to_string())
            .payload(payload)
            .encoding(encoding_for(type_name))
            .target(QueryTarget::BestMatching)
            .consolidation(ConsolidationMode::None)
            .timeout(timeout)
            .await
            .map_err(|e| zerr("query", key, e))?;
        match replies.recv_async().await {
            Ok(reply) => match reply.result() {
                Ok(sample) => Ok(Envelope::from_sample(sample)),
                Err(err) => Err(BusError::Remote {
                    key: key.to_string(),
                    reason: String::from_utf8_lossy(&err.payload().to_bytes()).into_owned(),
                }),
            },
            // The channel closes without a reply when the timeout expires or nobody answers.
            Err(_) => Err(BusError::Timeout { key: key.to_string(), timeout_ms: timeout.as_millis() as u64 }),
        }
    }

    /// A clock that follows simulation time published on `sim/clock` (a background task feeds it for
    /// as long as the session is open).
    pub async fn sim_clock(&self) -> Result<crate::clock::Clock, BusError> {
        let sub = self.subscriber(&crate::keys::sim_clock()).await?;
        let (clock, feed) = crate::clock::Clock::follower();
        tokio::spawn(async move {
            loop {
                match sub.recv().await {
                    Ok(received) => feed.set(received.msg.clock.as_ns()),
                    Err(BusError::Closed(_)) => break,
                    Err(e) => tracing::warn!("sim clock: {e}"),
                }
            }
        });
        Ok(clock)
    }

    /// Declares a liveliness token (`uav/<id>/alive`, `ground/<gid>/alive`); dropped = gone.
    pub async fn liveliness_token(&self, key: &Key<Alive>) -> Result<LivelinessToken, BusError> {
        match &self.inner {
            BusInner::Memory(net) => Ok(LivelinessToken(TokenInner::Memory(net.token(key.as_str())?))),
            BusInner::Zenoh(session) => session
                .liveliness()
                .declare_token(key.as_str().to_string())
                .await
                .map(|t| LivelinessToken(TokenInner::Zenoh(t)))
                .map_err(|e| zerr("declare liveliness token", key.as_str(), e)),
        }
    }

    /// The ids whose liveliness tokens currently match `pattern` (for example every drone).
    pub async fn alive(&self, pattern: &Key<Alive>, timeout: Duration) -> Result<Vec<Id>, BusError> {
        let session = match &self.inner {
            BusInner::Zenoh(s) => s,
            BusInner::Memory(net) => {
                let mut ids: Vec<Id> = net
                    .tokens(pattern.as_str())?
                    .iter()
                    .filter_map(|k| crate::keys::parse(k).and_then(|(id, _)| id))
                    .collect();
                ids.sort();
                ids.dedup();
                return Ok(ids);
            }
        };
        let replies = session
            .liveliness()
            .get(pattern.as_str().to_string())
            .timeout(timeout)
            .await
            .map_err(|e| zerr("liveliness get", pattern.as_str(), e))?;
        let mut ids = Vec::new();
        while let Ok(reply) = replies.recv_async().await {
            if let Ok(sample) = reply.result()
                && let Some((Some(id), _)) = crate::keys::parse(sample.key_expr().as_str())
                && !ids.contains(&id)
            {
                ids.push(id);
            }
        }
        ids.sort();
        Ok(ids)
    }

    /// Follows liveliness changes on `pattern`, including those present at declaration.
    pub async fn liveliness_events(&self, pattern: &Key<Alive>) -> Result<LivelinessEvents, BusError> {
        let inner = match &self.inner {
            BusInner::Memory(net) => LivelinessInner::Memory(net.watch(pattern.as_str())?),
            BusInner::Zenoh(session) => LivelinessInner::Zenoh(
                session
                    .liveliness()
                    .declare_subscriber(pattern.as_str().to_string())
                    .history(true)
                    .with(zenoh::handlers::FifoChannel::new(RELIABLE_DEPTH))
                    .await
                    .map_err(|e| zerr("liveliness subscribe", pattern.as_str(), e))?,
            ),
        };
        Ok(LivelinessEvents { inner, key: pattern.as_str().to_string() })
    }
}

/// A liveliness token (`uav/<id>/alive`, ...): the holder is visible while it lives.
pub struct LivelinessToken(TokenInner);

// Each variant undeclares its token when dropped.
enum TokenInner {
    Zenoh(zenoh::liveliness::LivelinessToken),
    Memory(memory::MemoryToken),
}

impl LivelinessToken {
    /// Withdraws the token now (dropping it does too).
    pub async fn undeclare(self) -> Result<(), BusError> {
        match self.0 {
            TokenInner::Zenoh(t) => t.undeclare().await.map_err(|e| zerr("undeclare token", "", e)),
            TokenInner::Memory(t) => {
                drop(t);
                Ok(())
            }
        }
    }
}

/// A typed publisher; it sizes each encode buffer from the previous message.
pub struct Publisher<T> {
    raw: RawPublisher,
    size_hint: usize,
    _type: std::marker::PhantomData<fn(T)>,
}

impl<T: Message> Publisher<T> {
    /// Encodes and publishes one message.
    pub async fn put(&mut self, msg: &T) -> Result<(), BusError> {
        // Zenoh takes ownership of the bytes, so each message gets its own buffer, sized to fit.
        let mut payload = Vec::with_capacity(self.size_hint);
        codec::encode_into(msg, &mut payload)
            .map_err(|source| BusError::Codec { key: self.raw.key.clone(), source })?;
        self.size_hint = payload.len();
        self.raw.put(payload).await
    }

    /// The key published on.
    pub fn key(&self) -> &str {
        &self.raw.key
    }
}

/// An untyped publisher of already-encoded payloads.
pub struct RawPublisher {
    inner: PublisherInner,
    key: String,
}

enum PublisherInner {
    Zenoh(zenoh::pubsub::Publisher<'static>),
    /// The network and the type name samples carry.
    Memory(Arc<memory::Network>, String),
}

impl RawPublisher {
    /// Publishes an encoded payload.
    pub async fn put(&self, payload: Vec<u8>) -> Result<(), BusError> {
        check_size(&self.key, payload.len())?;
        match &self.inner {
            PublisherInner::Zenoh(p) => p.put(payload).await.map_err(|e| zerr("put", &self.key, e)),
            PublisherInner::Memory(net, type_name) => {
                net.publish(Envelope { key: self.key.clone(), type_name: type_name.clone(), payload }).await
            }
        }
    }
}

enum RawSubscriberInner {
    Ring(zenoh::pubsub::Subscriber<RingChannelHandler<Sample>>),
    Fifo(zenoh::pubsub::Subscriber<FifoChannelHandler<Sample>>),
    Memory(Arc<memory::Queue<Envelope>>),
}

/// An untyped subscriber yielding envelopes.
pub struct RawSubscriber {
    inner: RawSubscriberInner,
    key: String,
}

impl RawSubscriber {
    /// The next sample put on a matching key (deletes are skipped).
    pub async fn recv(&self) -> Result<Envelope, BusError> {
        loop {
            let sample = match &self.inner {
                RawSubscriberInner::Ring(s) => s.recv_async().await,
                RawSubscriberInner::Fifo(s) => s.recv_async().await,
                RawSubscriberInner::Memory(q) => return Ok(q.pop().await),
            }
            .map_err(|_| BusError::Closed(self.key.clone()))?;
            if sample.kind() == SampleKind::Put {
                return Ok(Envelope::from_sample(&sample));
            }
        }
    }

    /// The next sample if one is already waiting (never waits; deletes are skipped).
    pub fn try_recv(&self) -> Result<Option<Envelope>, BusError> {
        loop {
            let sample = match &self.inner {
                RawSubscriberInner::Ring(s) => s.try_recv(),
                RawSubscriberInner::Fifo(s) => s.try_recv(),
                RawSubscriberInner::Memory(q) => return Ok(q.try_pop()),
            }
            .map_err(|_| BusError::Closed(self.key.clone()))?;
            match sample {
                None => return Ok(None),
                Some(sample) if sample.kind() == SampleKind::Put => {
                    return Ok(Some(Envelope::from_sample(&sample)));
                }
                Some(_) => {}
            }
        }
    }

    /// The key expression subscribed to.
    pub fn key(&self) -> &str {
        &self.key
    }
}

/// Samples and requests that did not decode, in this process.
static MALFORMED_INPUTS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// How many samples and requests this process's nodes received that did not decode (health
/// reports it).
pub fn malformed_inputs() -> u64 {
    MALFORMED_INPUTS.load(std::sync::atomic::Ordering::Relaxed)
}

/// Logs a sample or request on `key` that did not decode and counts it ([`malformed_inputs`]): the
/// one thing to do with bad input, besides skipping or refusing it.
pub fn note_malformed(key: &str, error: &dyn std::fmt::Display) {
    MALFORMED_INPUTS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    tracing::warn!("malformed input on {key}: {error}");
}

/// A received message with the key it came on.
#[derive(Debug, Clone, PartialEq)]
pub struct Received<T> {
    /// Concrete key.
    pub key: String,
    /// Decoded message.
    pub msg: T,
}

/// A typed subscriber.
pub struct Subscriber<T> {
    raw: RawSubscriber,
    _type: std::marker::PhantomData<fn() -> T>,
}

impl<T: Message> Subscriber<T> {
    /// The next message; a wrong type or malformed payload is an error (the stream stays usable).
    pub async fn recv(&self) -> Result<Received<T>, BusError> {
        let envelope = self.raw.recv().await?;
        let msg = envelope.decode()?;
        Ok(Received { key: envelope.key, msg })
    }

    /// The next well-formed message: malformed samples (anyone on the network may put one) are
    /// logged and skipped. An error only when the subscription is closed.
    pub async fn recv_valid(&self) -> Result<Received<T>, BusError> {
        loop {
            match self.recv().await {
                Err(e @ BusError::Closed(_)) => return Err(e),
                Err(e) => note_malformed(self.raw.key(), &e),
                ok => return ok,
            }
        }
    }

    /// The next message if one is already waiting (never waits).
    pub fn try_recv(&self) -> Result<Option<Received<T>>, BusError> {
        let Some(envelope) = self.raw.try_recv()? else { return Ok(None) };
        let msg = envelope.decode()?;
        Ok(Some(Received { key: envelope.key, msg }))
    }

    /// Every message already waiting, in order; malformed samples (anyone on the network may put
    /// one) are logged and skipped rather than ending the drain.
    pub fn drain(&self) -> impl Iterator<Item = Received<T>> + '_ {
        std::iter::from_fn(move || {
            loop {
                match self.try_recv() {
                    Ok(next) => return next,
                    Err(BusError::Closed(_)) => return None,
                    Err(e) => note_malformed(self.raw.key(), &e),
                }
            }
        })
    }
}

/// An untyped queryable.
pub struct RawQueryable {
    inner: QueryableInner,
    key: String,
}

enum QueryableInner {
    Zenoh(zenoh::query::Queryable<FifoChannelHandler<Query>>),
    Memory(Arc<memory::Queue<memory::MemoryQuery>>),
}

/// One incoming request.
pub struct Request {
    query: RequestInner,
    /// The request payload (may be empty for snapshot-style services).
    pub envelope: Envelope,
}

enum RequestInner {
    Zenoh(Query),
    Memory(memory::MemoryQuery),
}

impl Request {
    /// Answers with `msg` on the queried key.
    pub async fn reply<T: Message>(&self, msg: &T) -> Result<(), BusError> {
        let payload = codec::encode(msg)
            .map_err(|source| BusError::Codec { key: self.envelope.key.clone(), source })?;
        self.reply_raw(T::TYPE_NAME, payload).await
    }

    /// Answers with an encoded payload.
    pub async fn reply_raw(&self, type_name: &str, payload: Vec<u8>) -> Result<(), BusError> {
        check_size(&self.envelope.key, payload.len())?;
        match &self.query {
            RequestInner::Zenoh(query) => {
                let key = query.key_expr().clone();
                query
                    .reply(key.clone(), payload)
                    .encoding(encoding_for(type_name))
                    .await
                    .map_err(|e| zerr("reply", key.as_str(), e))
            }
            RequestInner::Memory(query) => {
                let key = self.envelope.key.clone();
                query.answer(Ok(Envelope { key, type_name: type_name.to_string(), payload }));
                Ok(())
            }
        }
    }

    /// Answers with an error text.
    pub async fn reply_err(&self, reason: &str) -> Result<(), BusError> {
        match &self.query {
            RequestInner::Zenoh(query) => query
                .reply_err(reason.to_string())
                .await
                .map_err(|e| zerr("reply error", query.key_expr().as_str(), e)),
            RequestInner::Memory(query) => {
                query.answer(Err(reason.to_string()));
                Ok(())
            }
        }
    }
}

impl RawQueryable {
    /// The next request.
    pub async fn recv(&self) -> Result<Request, BusError> {
        let query = match &self.inner {
            QueryableInner::Memory(q) => {
                let query = q.pop().await;
                return Ok(Request { envelope: query.envelope.clone(), query: RequestInner::Memory(query) });
            }
            QueryableInner::Zenoh(q) => {
                q.recv_async().await.map_err(|_| BusError::Closed(self.key.clone()))?
            }
        };
        let envelope = Envelope {
            key: query.key_expr().as_str().to_string(),
            type_name: query.encoding().map(type_name_of).unwrap_or_default(),
            payload: query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default(),
        };
        Ok(Request { query: RequestInner::Zenoh(query), envelope })
    }

    /// The next request that names one service: a wildcard query (`uav/**`) that reaches this
    /// queryable is refused with the reason and counted, since access control judges a query by
    /// its key expression and a command must be addressed to its key. An error only when closed.
    pub async fn recv_named(&self) -> Result<Request, BusError> {
        loop {
            let request = self.recv().await?;
            if !is_wild(&request.envelope.key) {
                return Ok(request);
            }
            let why = format!(
                "a wildcard query ({}) names no service: ask {} itself",
                request.envelope.key, self.key
            );
            note_malformed(&self.key, &why);
            let _ = request.reply_err(&why).await;
        }
    }
}

/// A key expression with wildcards (`*`, `**`, `$*`).
pub(crate) fn is_wild(key: &str) -> bool {
    key.contains('*')
}

/// A typed queryable.
pub struct Queryable<Req, Rep> {
    raw: RawQueryable,
    _type: std::marker::PhantomData<fn() -> (Req, Rep)>,
}

impl<Req: Message, Rep: Message> Queryable<Req, Rep> {
    /// The next request, decoded; answer it through the returned [`Responder`].
    pub async fn recv(&self) -> Result<(Req, Responder<Rep>), BusError> {
        let request = self.raw.recv_named().await?;
        match request.envelope.decode::<Req>() {
            Ok(req) => Ok((req, Responder { request, _reply: std::marker::PhantomData })),
            Err(e) => {
                // Tell the caller why instead of leaving it to time out; the error is returned too.
                note_malformed(&request.envelope.key, &e);
                let _ = request.reply_err(&e.to_string()).await;
                Err(e)
            }
        }
    }
}

/// Answers one request to a typed service, with its reply type.
pub struct Responder<Rep> {
    request: Request,
    _reply: std::marker::PhantomData<fn() -> Rep>,
}

impl<Rep: Message> Responder<Rep> {
    /// Answers with `reply`.
    pub async fn reply(&self, reply: &Rep) -> Result<(), BusError> {
        self.request.reply(reply).await
    }

    /// Answers with an error text.
    pub async fn reply_err(&self, reason: &str) -> Result<(), BusError> {
        self.request.reply_err(reason).await
    }
}

/// A liveliness change.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Liveliness {
    /// A token appeared.
    Alive(Id),
    /// A token went away (process ended or lost).
    Gone(Id),
}

/// A stream of liveliness changes.
pub struct LivelinessEvents {
    inner: LivelinessInner,
    key: String,
}

enum LivelinessInner {
    Zenoh(zenoh::pubsub::Subscriber<FifoChannelHandler<Sample>>),
    Memory(Arc<memory::Queue<Liveliness>>),
}

impl LivelinessEvents {
    /// The next change.
    pub async fn recv(&self) -> Result<Liveliness, BusError> {
        let inner = match &self.inner {
            LivelinessInner::Zenoh(s) => s,
            LivelinessInner::Memory(q) => return Ok(q.pop().await),
        };
        loop {
            let sample = inner.recv_async().await.map_err(|_| BusError::Closed(self.key.clone()))?;
            if let Some((Some(id), _)) = crate::keys::parse(sample.key_expr().as_str()) {
                return Ok(match sample.kind() {
                    SampleKind::Put => Liveliness::Alive(id),
                    SampleKind::Delete => Liveliness::Gone(id),
                });
            }
        }
    }
}
