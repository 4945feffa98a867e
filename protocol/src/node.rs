//! Nodes are state machines: messages and time in, messages out.
//!
//! A node never touches the network or the clock. It declares its [`Input`]s and services, and each
//! call hands it the current time and an [`Outbox`] to fill. CPU-heavy work (a search through an
//! image, a plan) is an effect too: the node hands the host a [`Work`] and gets its result back
//! through [`Node::on_computed`] before any other event, so a node never sees the world change
//! between asking for work and its result, and never blocks the async threads. A request that needs
//! such work is answered later ([`Answer::Later`], then [`Outbox::answer`]). Two hosts run the same nodes:
//! [`crate::host::ZenohHost`] over real Zenoh sessions (deployment, one or many nodes per process), and
//! [`crate::lockstep::Lockstep`] in-process on a simulated bus with simulated time, no sleeping and a
//! deterministic order, so whole missions run far faster than real time and repeat exactly.

use std::any::Any;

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

/// CPU-heavy work a node hands its host: run off the async threads (or inline, in lockstep).
pub struct Work(Box<dyn FnOnce() -> Box<dyn Any + Send> + Send>);

impl Work {
    /// Runs the work, catching a panic as an error: a bad input must not take the process down.
    pub fn run(self) -> Computed {
        Computed(
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(self.0))
                .map_err(|_| "the work panicked".into()),
        )
    }

    /// The work itself, for a host that runs it elsewhere (a blocking thread).
    pub fn into_inner(self) -> Box<dyn FnOnce() -> Box<dyn Any + Send> + Send> {
        self.0
    }
}

impl std::fmt::Debug for Work {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Work")
    }
}

/// The result of a [`Work`]: the value it returned, or why there is none.
#[derive(Debug)]
pub struct Computed(Result<Box<dyn Any + Send>, String>);

impl Computed {
    /// A result the host obtained some other way (a blocking thread that ended).
    pub fn new(result: Result<Box<dyn Any + Send>, String>) -> Self {
        Self(result)
    }

    /// The value as the type the work returned; an error if it panicked or is of another type.
    pub fn take<T: 'static>(self) -> Result<T, String> {
        let value = self.0?;
        value
            .downcast::<T>()
            .map(|b| *b)
            .map_err(|_| format!("the work returned no {}", std::any::type_name::<T>()))
    }
}

/// Identifies a request a node answers later, within one host.
pub type RequestId = u64;

/// How a node answers a request.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Answer {
    /// The reply, now.
    Reply(Reply),
    /// Refused, with the reason the caller sees.
    Refuse(String),
    /// Through [`Outbox::answer`] with the request's id, once work it queued is done.
    Later,
}

impl From<Result<Reply, String>> for Answer {
    fn from(r: Result<Reply, String>) -> Self {
        r.map_or_else(Answer::Refuse, Answer::Reply)
    }
}

/// Something a node wants sent.
#[derive(Debug)]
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
    /// Run CPU-heavy work; its result comes back through [`Node::on_computed`] before any other event.
    Compute {
        /// Caller's token echoed with the result.
        token: u64,
        /// The work.
        work: Work,
    },
    /// Answer a request the node took with [`Answer::Later`].
    Answer {
        /// The request.
        request: RequestId,
        /// The reply, or the reason for refusing.
        answer: Result<Reply, String>,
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

    /// Queues a request already encoded, on a key outside the table (an example's, a test's).
    pub fn query_raw(&mut self, envelope: Envelope, token: u64, timeout_ns: u64) {
        self.items.push(Outgoing::Query { envelope, token, timeout_ns });
    }

    /// Queues CPU-heavy `work`; its value comes back, with `token`, through [`Node::on_computed`].
    pub fn compute<R: Send + 'static>(&mut self, token: u64, work: impl FnOnce() -> R + Send + 'static) {
        let work = Work(Box::new(move || Box::new(work()) as Box<dyn Any + Send>));
        self.items.push(Outgoing::Compute { token, work });
    }

    /// Answers `request`, which the node took with [`Answer::Later`].
    pub fn answer(&mut self, request: RequestId, answer: Result<Reply, String>) {
        self.items.push(Outgoing::Answer { request, answer });
    }

    /// True if nothing is queued.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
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

    /// When the node next wants a tick, for a node with a timetable of its own rather than one
    /// period (the host asks after every call); `None` leaves it to the period. A time not after
    /// the last tick means one nanosecond after it: a node cannot hold its host at one instant.
    fn wake_ns(&self) -> Option<StampNs> {
        None
    }

    /// Called once before anything else.
    fn on_start(&mut self, _now_ns: StampNs, _out: &mut Outbox) {}

    /// A sample arrived on one of the inputs.
    fn on_message(&mut self, _now_ns: StampNs, _msg: &Envelope, _out: &mut Outbox) {}

    /// The tick period elapsed.
    fn on_tick(&mut self, _now_ns: StampNs, _out: &mut Outbox) {}

    /// A request arrived on one of the services: answered now, refused, or later through
    /// [`Outbox::answer`] with `id`.
    fn on_query(
        &mut self,
        _now_ns: StampNs,
        request: &Envelope,
        _id: RequestId,
        _out: &mut Outbox,
    ) -> Answer {
        Answer::Refuse(format!("{} serves no requests on {}", self.name(), request.key))
    }

    /// The result of work this node queued with `token`.
    fn on_computed(&mut self, _now_ns: StampNs, _token: u64, _result: Computed, _out: &mut Outbox) {}

    /// The reply to a query this node sent with `token`.
    fn on_reply(&mut self, _now_ns: StampNs, _token: u64, _reply: QueryResult, _out: &mut Outbox) {}

    /// Called once when the host stops (Ctrl-C, end of test): the last chance to publish.
    fn on_stop(&mut self, _now_ns: StampNs, _out: &mut Outbox) {}
}

#[cfg(test)]
mod tests {
    use super::*;

    fn work_of(out: &mut Outbox) -> Work {
        match out.drain().next() {
            Some(Outgoing::Compute { work, .. }) => work,
            other => unreachable!("queued {other:?}"),
        }
    }

    #[test]
    fn work_returns_its_value_and_a_panic_or_another_type_is_an_error() {
        let mut out = Outbox::default();
        out.compute(1, || 41_u32 + 1);
        assert_eq!(work_of(&mut out).run().take::<u32>(), Ok(42));
        out.compute(2, || 7_u8);
        assert!(work_of(&mut out).run().take::<u32>().unwrap_err().contains("u32"));
        out.compute(3, || -> u32 { std::panic::panic_any("a bad image") });
        assert_eq!(work_of(&mut out).run().take::<u32>(), Err("the work panicked".to_string()));
    }
}
