//! The bus in one process: the same publishers, subscribers, services and liveliness as over
//! Zenoh, delivered through in-memory queues in a fixed order (subscribers in the order they were
//! declared), so a host that runs every task on one thread with simulated time (the mission
//! lockstep) repeats exactly. Key expressions match as Zenoh's do.
//!
//! Queues keep the QoS of the Zenoh bus: a latest-wins subscriber keeps the newest
//! [`super::LATEST_DEPTH`] samples and drops the oldest; a reliable one holds
//! [`super::RELIABLE_DEPTH`] and then makes the publisher wait.

use std::collections::{BTreeMap, VecDeque};
use std::sync::{Arc, Mutex, PoisonError, Weak};

use tokio::sync::{Notify, oneshot};
use zenoh::key_expr::OwnedKeyExpr;

use super::{BusError, Envelope, LATEST_DEPTH, Liveliness, RELIABLE_DEPTH};
use crate::keys::Qos;

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// A bounded queue: full, it drops its oldest item (`drop_oldest`) or makes the sender wait.
pub(crate) struct Queue<T> {
    items: Mutex<VecDeque<T>>,
    capacity: usize,
    drop_oldest: bool,
    arrived: Notify,
    taken: Notify,
}

impl<T> Queue<T> {
    fn new(capacity: usize, drop_oldest: bool) -> Arc<Self> {
        Arc::new(Self {
            items: Mutex::new(VecDeque::with_capacity(capacity.min(64))),
            capacity,
            drop_oldest,
            arrived: Notify::new(),
            taken: Notify::new(),
        })
    }

    /// Queues `item` if there is room (a dropping queue always has room); else gives it back.
    fn offer(&self, item: T) -> Result<(), T> {
        let mut items = lock(&self.items);
        if items.len() >= self.capacity && self.drop_oldest {
            items.pop_front();
        }
        if items.len() >= self.capacity {
            return Err(item);
        }
        items.push_back(item);
        self.arrived.notify_one();
        Ok(())
    }

    async fn push(&self, mut item: T) {
        loop {
            let room = self.taken.notified();
            match self.offer(item) {
                Ok(()) => return,
                Err(back) => item = back,
            }
            room.await;
        }
    }

    pub(crate) fn try_pop(&self) -> Option<T> {
        let item = lock(&self.items).pop_front();
        if item.is_some() {
            self.taken.notify_one();
        }
        item
    }

    pub(crate) async fn pop(&self) -> T {
        loop {
            let arrived = self.arrived.notified();
            if let Some(item) = self.try_pop() {
                return item;
            }
            arrived.await;
        }
    }
}

/// A request as a memory queryable receives it.
pub(crate) struct MemoryQuery {
    pub(crate) envelope: Envelope,
    pub(crate) reply: Mutex<Option<oneshot::Sender<Result<Envelope, String>>>>,
}

impl MemoryQuery {
    /// Answers once; later answers are ignored, as Zenoh's first reply wins for our queries.
    pub(crate) fn answer(&self, answer: Result<Envelope, String>) {
        if let Some(tx) = lock(&self.reply).take() {
            let _ = tx.send(answer);
        }
    }
}

struct Route<T> {
    key: OwnedKeyExpr,
    queue: Weak<Queue<T>>,
}

#[derive(Default)]
struct State {
    subscribers: Vec<Route<Envelope>>,
    queryables: Vec<Route<MemoryQuery>>,
    watchers: Vec<Route<Liveliness>>,
    tokens: BTreeMap<u64, String>,
    next_token: u64,
}

/// Everything declared on an in-memory bus.
#[derive(Default)]
pub(crate) struct Network {
    state: Mutex<State>,
}

/// A liveliness token on a memory bus: gone when dropped.
pub(crate) struct MemoryToken {
    net: Arc<Network>,
    id: u64,
}

impl Drop for MemoryToken {
    fn drop(&mut self) {
        let key = lock(&self.net.state).tokens.remove(&self.id);
        if let Some(key) = key {
            self.net.announce(&key, false);
        }
    }
}

fn keyexpr(key: &str) -> Result<OwnedKeyExpr, BusError> {
    OwnedKeyExpr::autocanonize(key.to_string()).map_err(|e| super::zerr("key expression", key, e))
}

/// The live queues of `routes` matching `key` (dropped ones are pruned).
fn matching<T>(routes: &mut Vec<Route<T>>, key: &OwnedKeyExpr) -> Vec<Arc<Queue<T>>> {
    routes.retain(|r| r.queue.strong_count() > 0);
    routes.iter().filter(|r| r.key.intersects(key)).filter_map(|r| r.queue.upgrade()).collect()
}

impl Network {
    /// Delivers a sample to every matching subscriber, in declaration order.
    pub(crate) async fn publish(&self, envelope: Envelope) -> Result<(), BusError> {
        let key = keyexpr(&envelope.key)?;
        let queues = matching(&mut lock(&self.state).subscribers, &key);
        for q in queues {
            q.push(envelope.clone()).await;
        }
        Ok(())
    }

    pub(crate) fn subscribe(&self, key: &str, qos: Qos) -> Result<Arc<Queue<Envelope>>, BusError> {
        let queue = match qos {
            Qos::LatestWins => Queue::new(LATEST_DEPTH, true),
            Qos::Reliable => Queue::new(RELIABLE_DEPTH, false),
        };
        let route = Route { key: keyexpr(key)?, queue: Arc::downgrade(&queue) };
        lock(&self.state).subscribers.push(route);
        Ok(queue)
    }

    pub(crate) fn serve(&self, key: &str) -> Result<Arc<Queue<MemoryQuery>>, BusError> {
        let queue = Queue::new(RELIABLE_DEPTH, false);
        let route = Route { key: keyexpr(key)?, queue: Arc::downgrade(&queue) };
        lock(&self.state).queryables.push(route);
        Ok(queue)
    }

    /// Sends a request to the first matching service and waits for its answer.
    pub(crate) async fn query(
        &self,
        envelope: Envelope,
        timeout: std::time::Duration,
    ) -> Result<Envelope, BusError> {
        let key = envelope.key.clone();
        let timed_out = || BusError::Timeout { key: key.clone(), timeout_ms: timeout.as_millis() as u64 };
        let service = matching(&mut lock(&self.state).queryables, &keyexpr(&key)?).into_iter().next();
        let Some(service) = service else { return Err(timed_out()) };
        let (tx, rx) = oneshot::channel();
        service.push(MemoryQuery { envelope, reply: Mutex::new(Some(tx)) }).await;
        match tokio::time::timeout(timeout, rx).await {
            Ok(Ok(Ok(reply))) => Ok(reply),
            Ok(Ok(Err(reason))) => Err(BusError::Remote { key, reason }),
            // Dropped unanswered, or too late.
            Ok(Err(_)) | Err(_) => Err(timed_out()),
        }
    }

    pub(crate) fn token(self: &Arc<Self>, key: &str) -> Result<MemoryToken, BusError> {
        keyexpr(key)?;
        let id = {
            let mut s = lock(&self.state);
            s.next_token += 1;
            let id = s.next_token;
            s.tokens.insert(id, key.to_string());
            id
        };
        self.announce(key, true);
        Ok(MemoryToken { net: self.clone(), id })
    }

    /// Tells the watchers of `key` that a token appeared or went.
    fn announce(&self, key: &str, alive: bool) {
        let Ok(k) = keyexpr(key) else { return };
        let Some((Some(id), _)) = crate::keys::parse(key) else { return };
        let queues = matching(&mut lock(&self.state).watchers, &k);
        for q in queues {
            let event = if alive { Liveliness::Alive(id.clone()) } else { Liveliness::Gone(id.clone()) };
            // Watchers' queues drop their oldest event when full, so this never waits (it runs in
            // a token's drop).
            let _ = q.offer(event);
        }
    }

    /// The keys of live tokens matching `pattern`, oldest first.
    pub(crate) fn tokens(&self, pattern: &str) -> Result<Vec<String>, BusError> {
        let p = keyexpr(pattern)?;
        let s = lock(&self.state);
        Ok(s.tokens.values().filter(|k| keyexpr(k).is_ok_and(|k| p.intersects(&k))).cloned().collect())
    }

    /// Liveliness changes on `pattern`, starting with the tokens alive now.
    pub(crate) fn watch(&self, pattern: &str) -> Result<Arc<Queue<Liveliness>>, BusError> {
        let queue = Queue::new(RELIABLE_DEPTH, true);
        for key in self.tokens(pattern)? {
            if let Some((Some(id), _)) = crate::keys::parse(&key) {
                let _ = queue.offer(Liveliness::Alive(id));
            }
        }
        let route = Route { key: keyexpr(pattern)?, queue: Arc::downgrade(&queue) };
        lock(&self.state).watchers.push(route);
        Ok(queue)
    }
}
