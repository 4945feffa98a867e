//! The deterministic host: the same [`Node`]s on a simulated bus with simulated time.
//!
//! Time only moves when every message produced at the current instant has been delivered; then it jumps
//! to the earliest pending tick or delayed delivery. Ties are broken by node order, so a run depends
//! only on the nodes and their inputs: two runs with the same seed give the same result. Nothing sleeps.
//! A node's work runs inline and takes no simulated time.

use std::collections::{BTreeMap, HashMap, VecDeque};

use zenoh::key_expr::OwnedKeyExpr;

use crate::bus::{BusError, Envelope};
use crate::clock::StampNs;
use crate::msg::Message;
use crate::node::{Answer, Node, Outbox, Outgoing, Reply, RequestId};

/// Most deliveries allowed at one instant before the run is declared livelocked.
const MAX_DELIVERIES_PER_INSTANT: usize = 1_000_000;

/// Why a lockstep run stopped early.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum LockstepError {
    /// Nodes kept producing messages without time advancing.
    #[error("livelock at t={0} ns: more than {MAX_DELIVERIES_PER_INSTANT} deliveries without time advancing")]
    Livelock(StampNs),
    /// A node declared an input or service that is not a valid key expression.
    #[error("node {node}: invalid key expression `{key}`")]
    BadKey {
        /// Node name.
        node: String,
        /// The expression.
        key: String,
    },
}

enum Event {
    Deliver(Envelope),
    Reply { node: usize, token: u64, result: Result<Envelope, BusError> },
}

struct Slot {
    node: Box<dyn Node>,
    inputs: Vec<OwnedKeyExpr>,
    services: Vec<OwnedKeyExpr>,
    next_tick_ns: Option<StampNs>,
    last_tick_ns: Option<StampNs>,
}

/// A recorder of every sample matching a pattern, for tests and benchmarks.
#[derive(Debug, Default, Clone)]
pub struct Tap {
    /// (delivery time, sample) in order.
    pub samples: Vec<(StampNs, Envelope)>,
}

impl Tap {
    /// Decodes every sample of type `T` (others are skipped).
    pub fn decoded<T: Message>(&self) -> Vec<(StampNs, T)> {
        self.samples.iter().filter_map(|(t, e)| e.decode().ok().map(|m| (*t, m))).collect()
    }
}

/// Runs nodes in lockstep on simulated time.
pub struct Lockstep {
    slots: Vec<Slot>,
    now_ns: StampNs,
    ready: VecDeque<Event>,
    // Delayed events keyed by (due time, insertion counter) so equal times keep insertion order.
    delayed: BTreeMap<(StampNs, u64), Event>,
    counter: u64,
    routes: HashMap<String, Vec<usize>>,
    taps: Vec<(OwnedKeyExpr, Tap)>,
    started: bool,
    // Requests answered later: who asked (a node and its token, or `None` from outside).
    pending: HashMap<RequestId, (String, Option<(usize, u64)>)>,
    // Answers to outside requests, taken by `query`.
    answered: HashMap<RequestId, Result<Reply, String>>,
    next_request: RequestId,
    /// Latency added to every delivery: models the network (0 = same instant).
    pub latency_ns: u64,
    delivered: u64,
}

impl Default for Lockstep {
    fn default() -> Self {
        Self::new()
    }
}

fn keyexpr(node: &str, key: &str) -> Result<OwnedKeyExpr, LockstepError> {
    OwnedKeyExpr::autocanonize(key.to_string())
        .map_err(|_| LockstepError::BadKey { node: node.to_string(), key: key.to_string() })
}

impl Lockstep {
    /// An empty host at t = 0.
    pub fn new() -> Self {
        Self {
            slots: Vec::new(),
            now_ns: 0,
            ready: VecDeque::new(),
            delayed: BTreeMap::new(),
            counter: 0,
            routes: HashMap::new(),
            taps: Vec::new(),
            started: false,
            pending: HashMap::new(),
            answered: HashMap::new(),
            next_request: 0,
            latency_ns: 0,
            delivered: 0,
        }
    }

    /// Adds a node; nodes added later run after earlier ones at the same instant.
    pub fn add(&mut self, node: Box<dyn Node>) -> Result<usize, LockstepError> {
        let name = node.name().to_string();
        let inputs = node.inputs().iter().map(|i| keyexpr(&name, &i.key)).collect::<Result<_, _>>()?;
        let services = node.services().iter().map(|k| keyexpr(&name, k)).collect::<Result<_, _>>()?;
        let next_tick_ns = node.period_ns().map(|_| self.now_ns);
        self.slots.push(Slot { node, inputs, services, next_tick_ns, last_tick_ns: None });
        self.routes.clear();
        Ok(self.slots.len() - 1)
    }

    /// Records every sample on keys matching `pattern` from now on; returns the tap's index.
    pub fn tap(&mut self, pattern: &str) -> Result<usize, LockstepError> {
        self.taps.push((keyexpr("tap", pattern)?, Tap::default()));
        Ok(self.taps.len() - 1)
    }

    /// A tap's recording.
    pub fn tapped(&self, tap: usize) -> &Tap {
        &self.taps[tap].1
    }

    /// Current simulated time.
    pub fn now_ns(&self) -> StampNs {
        self.now_ns
    }

    /// Samples delivered so far (for statistics).
    pub fn delivered(&self) -> u64 {
        self.delivered
    }

    /// Injects a sample as if published from outside the nodes.
    pub fn publish<T: Message>(&mut self, key: &str, msg: &T) -> Result<(), BusError> {
        let envelope = Envelope::encode(key, msg)?;
        self.ready.push_back(Event::Deliver(envelope));
        Ok(())
    }

    /// Sends a request to the node serving `key` and returns its answer at once (a timeout if the
    /// node does not answer at this instant).
    pub fn query(&mut self, envelope: &Envelope) -> Result<Envelope, BusError> {
        self.start();
        let result = self.serve(envelope, None).and_then(|answer| {
            answer.ok_or_else(|| BusError::Timeout { key: envelope.key.clone(), timeout_ms: 0 })
        });
        // Deliver what the server published while answering, without advancing time. Livelock here
        // would show up on the next run_until as well, so the answer is returned regardless.
        let _ = self.settle();
        result
    }

    /// Runs until simulated time reaches `end_ns` or `stop` returns true after an instant.
    pub fn run_until(
        &mut self,
        end_ns: StampNs,
        mut stop: impl FnMut(&Self) -> bool,
    ) -> Result<(), LockstepError> {
        self.start();
        loop {
            self.settle()?;
            if stop(self) {
                return Ok(());
            }
            let next_tick = self.slots.iter().filter_map(|s| s.next_tick_ns).min();
            let next_delayed = self.delayed.keys().next().map(|(t, _)| *t);
            let Some(next) = [next_tick, next_delayed].into_iter().flatten().min() else {
                self.now_ns = end_ns;
                return Ok(());
            };
            if next > end_ns {
                self.now_ns = end_ns;
                return Ok(());
            }
            // A node may ask to wake at once (wake_ns); time never goes back.
            self.now_ns = next.max(self.now_ns);
            while let Some(entry) = self.delayed.first_entry() {
                if entry.key().0 > self.now_ns {
                    break;
                }
                self.ready.push_back(entry.remove());
            }
            self.settle()?;
            for i in 0..self.slots.len() {
                if self.slots[i].next_tick_ns.is_some_and(|t| t <= self.now_ns) {
                    let period = self.slots[i].node.period_ns().unwrap_or(u64::MAX).max(1);
                    self.slots[i].next_tick_ns = self.slots[i].next_tick_ns.map(|t| t.saturating_add(period));
                    self.slots[i].last_tick_ns = Some(self.now_ns);
                    let mut out = Outbox::default();
                    self.slots[i].node.on_tick(self.now_ns, &mut out);
                    self.flush(i, &mut out);
                    self.settle()?;
                }
            }
        }
    }

    /// Calls every node's `on_stop` and delivers what they publish.
    pub fn stop(&mut self) -> Result<(), LockstepError> {
        for i in 0..self.slots.len() {
            let mut out = Outbox::default();
            self.slots[i].node.on_stop(self.now_ns, &mut out);
            self.flush(i, &mut out);
        }
        self.settle()
    }

    fn start(&mut self) {
        if self.started {
            return;
        }
        self.started = true;
        for i in 0..self.slots.len() {
            let mut out = Outbox::default();
            self.slots[i].node.on_start(self.now_ns, &mut out);
            self.flush(i, &mut out);
        }
    }

    fn settle(&mut self) -> Result<(), LockstepError> {
        let mut count = 0usize;
        while let Some(event) = self.ready.pop_front() {
            count += 1;
            if count > MAX_DELIVERIES_PER_INSTANT {
                return Err(LockstepError::Livelock(self.now_ns));
            }
            match event {
                Event::Deliver(envelope) => self.deliver(&envelope),
                Event::Reply { node, token, result } => {
                    let mut out = Outbox::default();
                    self.slots[node].node.on_reply(self.now_ns, token, result, &mut out);
                    self.flush(node, &mut out);
                }
            }
        }
        Ok(())
    }

    fn deliver(&mut self, envelope: &Envelope) {
        self.delivered += 1;
        let Ok(key) = keyexpr("bus", &envelope.key) else { return };
        for (pattern, tap) in &mut self.taps {
            if pattern.intersects(&key) {
                tap.samples.push((self.now_ns, envelope.clone()));
            }
        }
        let slots = &self.slots;
        let targets = self
            .routes
            .entry(envelope.key.clone())
            .or_insert_with(|| {
                (0..slots.len()).filter(|&i| slots[i].inputs.iter().any(|p| p.intersects(&key))).collect()
            })
            .clone();
        for i in targets {
            let mut out = Outbox::default();
            self.slots[i].node.on_message(self.now_ns, envelope, &mut out);
            self.flush(i, &mut out);
        }
    }

    /// Asks the server of `request`'s key; `Ok(None)` when it answers later (to `from`).
    fn serve(
        &mut self,
        request: &Envelope,
        from: Option<(usize, u64)>,
    ) -> Result<Option<Envelope>, BusError> {
        let Ok(key) = keyexpr("bus", &request.key) else {
            return Err(BusError::Timeout { key: request.key.clone(), timeout_ms: 0 });
        };
        let Some(server) =
            (0..self.slots.len()).find(|&i| self.slots[i].services.iter().any(|p| p.intersects(&key)))
        else {
            return Err(BusError::Timeout { key: request.key.clone(), timeout_ms: 0 });
        };
        self.next_request += 1;
        let id = self.next_request;
        let mut out = Outbox::default();
        let answer = self.slots[server].node.on_query(self.now_ns, request, id, &mut out);
        if answer == Answer::Later {
            self.pending.insert(id, (request.key.clone(), from));
        }
        self.flush(server, &mut out);
        let answer = match answer {
            Answer::Reply(reply) => Ok(reply),
            Answer::Refuse(reason) => Err(reason),
            Answer::Later => match self.answered.remove(&id) {
                Some(answer) => answer,
                None => return Ok(None),
            },
        };
        reply_envelope(&request.key, answer).map(Some)
    }

    fn schedule(&mut self, event: Event, delay_ns: u64) {
        if delay_ns == 0 {
            self.ready.push_back(event);
        } else {
            self.counter += 1;
            self.delayed.insert((self.now_ns + delay_ns, self.counter), event);
        }
    }

    fn flush(&mut self, from: usize, out: &mut Outbox) {
        let slot = &mut self.slots[from];
        if let Some(wake) = slot.node.wake_ns() {
            slot.next_tick_ns = Some(wake.max(slot.last_tick_ns.map_or(0, |t| t + 1)));
        }
        let items: Vec<Outgoing> = out.drain().collect();
        for item in items {
            match item {
                Outgoing::Publish { envelope, .. } => {
                    self.schedule(Event::Deliver(envelope), self.latency_ns);
                }
                Outgoing::Query { envelope, token, timeout_ns } => {
                    let result = match self.serve(&envelope, Some((from, token))) {
                        Ok(Some(reply)) => Ok(reply),
                        // Answered later: the answer is routed to the caller then.
                        Ok(None) => continue,
                        Err(e) => Err(e),
                    };
                    let delay = match &result {
                        // Nobody serves the key: the caller learns it when its timeout expires.
                        Err(BusError::Timeout { .. }) => timeout_ns,
                        _ => 2 * self.latency_ns,
                    };
                    let result = result.map_err(|e| match e {
                        BusError::Timeout { key, .. } => {
                            BusError::Timeout { key, timeout_ms: timeout_ns / 1_000_000 }
                        }
                        other => other,
                    });
                    self.schedule(Event::Reply { node: from, token, result }, delay);
                }
                Outgoing::Compute { token, work } => {
                    let result = work.run();
                    let mut more = Outbox::default();
                    self.slots[from].node.on_computed(self.now_ns, token, result, &mut more);
                    self.flush(from, &mut more);
                }
                Outgoing::Answer { request, answer } => match self.pending.remove(&request) {
                    Some((_, None)) => {
                        self.answered.insert(request, answer);
                    }
                    Some((key, Some((node, token)))) => {
                        let result = reply_envelope(&key, answer);
                        self.schedule(Event::Reply { node, token, result }, 2 * self.latency_ns);
                    }
                    None => tracing::warn!("lockstep: an answer to no pending request {request}"),
                },
            }
        }
    }
}

fn reply_envelope(key: &str, answer: Result<Reply, String>) -> Result<Envelope, BusError> {
    match answer {
        Ok(reply) => {
            Ok(Envelope { key: key.to_string(), type_name: reply.type_name, payload: reply.payload })
        }
        Err(reason) => Err(BusError::Remote { key: key.to_string(), reason }),
    }
}
