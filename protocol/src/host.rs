//! The deployment host: [`Node`]s over a real Zenoh session, one tokio task per node.
//!
//! Each node's inputs and services are forwarded into one bounded queue, so a node handles one event at
//! a time and never needs a lock. Latest-wins inputs pass through a short ring first: a node that falls
//! behind sees the newest samples, not a growing backlog. Ticks follow the node's [`Clock`], so the same
//! node runs on real or simulated time. A node's [`crate::node::Work`] runs on a blocking thread
//! (inline under a lockstep clock) while that node waits for it; the other nodes go on.

use std::collections::{BTreeMap, HashMap};
use std::sync::{Arc, Mutex, PoisonError};

use tokio::sync::{mpsc, watch};
use tokio::task::JoinSet;

use crate::bus::{Bus, BusError, Envelope, RawPublisher, Request};
use crate::clock::{Clock, Stopwatch};
use crate::keys::Qos;
use crate::node::{Answer, Computed, Node, Outbox, Outgoing, QueryResult, RequestId};

/// Events queued per node.
const NODE_QUEUE: usize = 256;

/// Loop-time statistics of one node over the current window.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LoopStats {
    /// Calls in the window.
    pub count: u64,
    /// Sum of call durations.
    pub total_ms: f64,
    /// Longest call.
    pub max_ms: f64,
}

/// Shared loop-time statistics of every node in a process (read by the health node).
#[derive(Debug, Clone, Default)]
pub struct LoopMonitor(Arc<Mutex<BTreeMap<String, LoopStats>>>);

impl LoopMonitor {
    /// Records one call of `node` that took `ms`.
    pub fn record(&self, node: &str, ms: f64) {
        let mut map = self.0.lock().unwrap_or_else(PoisonError::into_inner);
        let s = map.entry(node.to_string()).or_default();
        s.count += 1;
        s.total_ms += ms;
        s.max_ms = s.max_ms.max(ms);
    }

    /// Returns the window's statistics and starts a new window.
    pub fn take_window(&self) -> BTreeMap<String, LoopStats> {
        let mut map = self.0.lock().unwrap_or_else(PoisonError::into_inner);
        let out = map.clone();
        for s in map.values_mut() {
            *s = LoopStats::default();
        }
        out
    }
}

enum Event {
    Message(Envelope),
    Query(Request),
    Reply(u64, QueryResult),
}

/// Runs nodes over Zenoh until shut down.
pub struct ZenohHost {
    bus: Bus,
    clock: Clock,
    nodes: Vec<Box<dyn Node>>,
    monitor: LoopMonitor,
}

impl ZenohHost {
    /// A host on `bus` with time from `clock`.
    pub fn new(bus: Bus, clock: Clock) -> Self {
        Self { bus, clock, nodes: Vec::new(), monitor: LoopMonitor::default() }
    }

    /// Adds a node.
    pub fn add(&mut self, node: Box<dyn Node>) {
        self.nodes.push(node);
    }

    /// The loop-time statistics every hosted node reports into.
    pub fn monitor(&self) -> LoopMonitor {
        self.monitor.clone()
    }

    /// Runs every node until `shutdown` turns true, then calls each node's `on_stop` and flushes its
    /// output. Fails if a subscription or queryable cannot be declared.
    pub async fn run(self, shutdown: watch::Receiver<bool>) -> Result<(), BusError> {
        let mut tasks = JoinSet::new();
        for node in self.nodes {
            let runner = NodeRunner::start(node, &self.bus, self.clock.clone(), self.monitor.clone()).await?;
            tasks.spawn(runner.run(shutdown.clone()));
        }
        while let Some(done) = tasks.join_next().await {
            if let Err(e) = done {
                tracing::error!("node task ended abnormally: {e}");
            }
        }
        Ok(())
    }
}

struct NodeRunner {
    node: Box<dyn Node>,
    bus: Bus,
    clock: Clock,
    monitor: LoopMonitor,
    tx: mpsc::Sender<Event>,
    rx: mpsc::Receiver<Event>,
    publishers: HashMap<String, RawPublisher>,
    forwarders: JoinSet<()>,
    // Requests the node answers later, by the id it was given.
    pending: HashMap<RequestId, Request>,
    next_request: RequestId,
}

impl NodeRunner {
    async fn start(
        node: Box<dyn Node>,
        bus: &Bus,
        clock: Clock,
        monitor: LoopMonitor,
    ) -> Result<Self, BusError> {
        let (tx, rx) = mpsc::channel(NODE_QUEUE);
        let mut forwarders = JoinSet::new();
        for input in node.inputs() {
            let sub = bus.raw_subscriber(&input.key, input.qos).await?;
            let tx = tx.clone();
            forwarders.spawn(async move {
                while let Ok(envelope) = sub.recv().await {
                    if tx.send(Event::Message(envelope)).await.is_err() {
                        break;
                    }
                }
            });
        }
        for key in node.services() {
            let queryable = bus.raw_queryable(&key).await?;
            let tx = tx.clone();
            forwarders.spawn(async move {
                while let Ok(request) = queryable.recv_named().await {
                    if tx.send(Event::Query(request)).await.is_err() {
                        break;
                    }
                }
            });
        }
        Ok(Self {
            node,
            bus: bus.clone(),
            clock,
            monitor,
            tx,
            rx,
            publishers: HashMap::new(),
            forwarders,
            pending: HashMap::new(),
            next_request: 0,
        })
    }

    async fn run(mut self, mut shutdown: watch::Receiver<bool>) {
        let name = self.node.name().to_string();
        let mut out = Outbox::default();
        self.node.on_start(self.clock.now_ns(), &mut out);
        self.flush(&mut out).await;
        let period = self.node.period_ns();
        let mut next_tick = period.map(|_| self.clock.now_ns());
        let mut last_tick: Option<u64> = None;
        loop {
            // A node with its own timetable says when it next wakes (never twice at one instant).
            if let Some(wake) = self.node.wake_ns() {
                next_tick = Some(wake.max(last_tick.map_or(0, |t| t + 1)));
            }
            if *shutdown.borrow() {
                break;
            }
            let tick = async {
                match next_tick {
                    Some(t) => self.clock.sleep_until(t).await,
                    None => std::future::pending().await,
                }
            };
            tokio::select! {
                biased;
                _ = shutdown.changed() => {}
                event = self.rx.recv() => {
                    let Some(event) = event else { break };
                    let watch = Stopwatch::start();
                    let now = self.clock.now_ns();
                    match event {
                        Event::Message(envelope) => self.node.on_message(now, &envelope, &mut out),
                        Event::Reply(token, result) => self.node.on_reply(now, token, result, &mut out),
                        Event::Query(request) => {
                            self.next_request += 1;
                            let id = self.next_request;
                            match self.node.on_query(now, &request.envelope, id, &mut out) {
                                Answer::Reply(reply) => send_answer(&name, request, Ok(reply)).await,
                                Answer::Refuse(reason) => send_answer(&name, request, Err(reason)).await,
                                Answer::Later => {
                                    self.pending.insert(id, request);
                                }
                            }
                        }
                    }
                    self.monitor.record(&name, watch.elapsed_ms());
                    self.flush(&mut out).await;
                }
                () = tick => {
                    let watch = Stopwatch::start();
                    let now = self.clock.now_ns();
                    last_tick = Some(now);
                    self.node.on_tick(now, &mut out);
                    self.monitor.record(&name, watch.elapsed_ms());
                    // Skip missed ticks instead of bursting to catch up.
                    let p = period.unwrap_or(u64::MAX).max(1);
                    let mut t = next_tick.unwrap_or(now).saturating_add(p);
                    if t <= now {
                        t = now.saturating_add(p);
                    }
                    next_tick = Some(t);
                    self.flush(&mut out).await;
                }
            }
        }
        self.node.on_stop(self.clock.now_ns(), &mut out);
        self.flush(&mut out).await;
        self.forwarders.abort_all();
    }

    /// Sends what the node queued, running its work in order; what the work's results make the
    /// node queue goes out too, before the next event.
    async fn flush(&mut self, out: &mut Outbox) {
        while !out.is_empty() {
            let items: Vec<Outgoing> = out.drain().collect();
            for item in items {
                self.send(item, out).await;
            }
        }
    }

    async fn send(&mut self, item: Outgoing, out: &mut Outbox) {
        match item {
            Outgoing::Publish { envelope, qos } => self.publish(envelope, qos).await,
            Outgoing::Query { envelope, token, timeout_ns } => {
                let bus = self.bus.clone();
                let tx = self.tx.clone();
                tokio::spawn(async move {
                    let timeout = std::time::Duration::from_nanos(timeout_ns);
                    let result =
                        bus.raw_query(&envelope.key, &envelope.type_name, envelope.payload, timeout).await;
                    let _ = tx.send(Event::Reply(token, result)).await;
                });
            }
            Outgoing::Compute { token, work } => {
                let watch = Stopwatch::start();
                let result = Computed::new(self.clock.compute(work.into_inner()).await);
                let now = self.clock.now_ns();
                self.node.on_computed(now, token, result, out);
                self.monitor.record(self.node.name(), watch.elapsed_ms());
            }
            Outgoing::Answer { request, answer } => {
                if let Some(r) = self.pending.remove(&request) {
                    send_answer(self.node.name(), r, answer).await;
                } else {
                    tracing::warn!("{}: an answer to no pending request {request}", self.node.name());
                }
            }
        }
    }

    async fn publish(&mut self, envelope: Envelope, qos: Qos) {
        if !self.publishers.contains_key(&envelope.key) {
            match self.bus.raw_publisher(&envelope.key, qos, &envelope.type_name).await {
                Ok(p) => {
                    self.publishers.insert(envelope.key.clone(), p);
                }
                Err(e) => {
                    tracing::error!("{}: {e}", self.node.name());
                    return;
                }
            }
        }
        if let Some(p) = self.publishers.get(&envelope.key)
            && let Err(e) = p.put(envelope.payload).await
        {
            tracing::warn!("{}: {e}", self.node.name());
        }
    }
}

async fn send_answer(node: &str, request: Request, answer: Result<crate::node::Reply, String>) {
    let sent = match answer {
        Ok(reply) => request.reply_raw(&reply.type_name, reply.payload).await,
        Err(reason) => request.reply_err(&reason).await,
    };
    if let Err(e) = sent {
        tracing::warn!("{node}: reply failed: {e}");
    }
}
