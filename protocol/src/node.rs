//! Nodes are state machines: messages and time in, messages out.
//!
//! A node never touches the network or the clock. It declares its [`Input`]s and services, and each
//! call hands it the current time and an [`Outbox`] to fill. Two hosts run the same nodes:
//! [`crate::host::ZenohHost`] over real Zenoh sessions (deployment, one or many nodes per process), and
//! [`crate::lockstep::Lockstep`] in-process on a simulated bus with simulated time, no sleeping and a
//! deterministic order, so whole missions run far faster than real time and repeat exactly.

use crate::bus::{BusError, Envelope};
use crate::clock::StampNs;
use crate::keys::{Key, Qos, ServiceKey};
use crate::msg::Message;

/// A subscription a node asks its host for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Input {
    /// Key expression (may contain wildcards).
    pub key: String,
    /// Delivery (latest-wins inputs may be thinned by the Zenoh host when the node falls behind).
    pub qos: Qos,
}

impl Input {
    /// Subscribes to `key` with its table QoS.
    pub fn of<T: Message>(key: &Key<T>) -> Self {
        Self { key: key.as_str().to_string(), qos: key.spec().qos }
    }
}

/// Something a node wants sent.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outgoing {
    /// Publish a sample.
    Publish {
        /// The sample.
        envelope: Envelope,
        /// Its delivery.
        qos: Qos,
    },
    /// Send a request; the first reply (or the failure) comes back through [`Node::on_reply`].
    Query {
        /// The request, addressed by its key.
        envelope: Envelope,
        /// Caller's token echoed in the reply.
        token: u64,
        /// Give up after this long.
        timeout_ns: u64,
    },
}

/// Messages a node produced during one call.
#[derive(Debug, Default)]
pub struct Outbox {
    items: Vec<Outgoing>,
}

impl Outbox {
    /// Queues a publication on `key`.
    pub fn publish<T: Message>(&mut self, key: &Key<T>, msg: &T) {
        match Envelope::encode(key.as_str(), msg) {
            Ok(envelope) => self.items.push(Outgoing::Publish { envelope, qos: key.spec().qos }),
            // Only a sequence longer than u32::MAX fails to encode; dropping it loudly is all we can do.
            Err(e) => tracing::error!("dropping message: {e}"),
        }
    }

    /// Queues a request to `service`; the reply comes back (as a `Rep`) through [`Node::on_reply`].
    pub fn query<Req: Message, Rep: Message>(
        &mut self,
        service: &ServiceKey<Req, Rep>,
        request: &Req,
        token: u64,
        timeout_ns: u64,
    ) {
        match Envelope::encode(service.as_str(), request) {
            Ok(envelope) => self.items.push(Outgoing::Query { envelope, token, timeout_ns }),
            Err(e) => tracing::error!("dropping request: {e}"),
        }
    }

    /// Takes everything queued so far.
    pub fn drain(&mut self) -> std::vec::Drain<'_, Outgoing> {
        self.items.drain(..)
    }
}

/// The answer to a query, as a node gives it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Reply {
    /// Reply type name.
    pub type_name: String,
    /// Encoded reply.
    pub payload: Vec<u8>,
}

impl Reply {
    /// Encodes a reply message.
    pub fn encode<T: Message>(msg: &T) -> Result<Self, String> {
        crate::codec::encode(msg)
            .map(|payload| Self { type_name: T::TYPE_NAME.to_string(), payload })
            .map_err(|e| e.to_string())
    }
}

/// What came back for a node's query.
pub type QueryResult = Result<Envelope, BusError>;

/// A state machine hosted by a [`crate::host::ZenohHost`] or a [`crate::lockstep::Lockstep`].
pub trait Node: Send {
    /// Name for logs and loop-time statistics.
    fn name(&self) -> &str;

    /// Keys to receive (none by default: a node that only ticks).
    fn inputs(&self) -> Vec<Input> {
        Vec::new()
    }

    /// Service keys this node answers through [`Node::on_query`].
    fn services(&self) -> Vec<String> {
        Vec::new()
    }

    /// Tick period; `None` for purely reactive nodes.
    fn period_ns(&self) -> Option<u64>;

    /// Called once before anything else.
    fn on_start(&mut self, _now_ns: StampNs, _out: &mut Outbox) {}

    /// A sample arrived on one of the inputs.
    fn on_message(&mut self, _now_ns: StampNs, _msg: &Envelope, _out: &mut Outbox) {}

    /// The tick period elapsed.
    fn on_tick(&mut self, _now_ns: StampNs, _out: &mut Outbox) {}

    /// A request arrived on one of the services; the reply or an error text goes back to the caller.
    fn on_query(&mut self, _now_ns: StampNs, request: &Envelope, _out: &mut Outbox) -> Result<Reply, String> {
        Err(format!("{} serves no requests on {}", self.name(), request.key))
    }

    /// The reply to a query this node sent with `token`.
    fn on_reply(&mut self, _now_ns: StampNs, _token: u64, _reply: QueryResult, _out: &mut Outbox) {}

    /// Called once when the host stops (Ctrl-C, end of test): the last chance to publish.
    fn on_stop(&mut self, _now_ns: StampNs, _out: &mut Outbox) {}
}
