//! MAVLink inside one process, for a lockstep host: the simulator's in-memory autopilot on one end,
//! a [`super::Fc`] link on the other, MAVLink 2 datagrams between them in bounded queues. The host
//! registers a link under a name; `memory://NAME` opens it, so the drone's fc node connects by URL
//! as it does to PX4.
//!
//! A full queue drops its oldest datagram, as a congested UDP link loses frames.

use std::collections::{BTreeMap, VecDeque};
use std::sync::{Arc, Mutex, PoisonError};

use mavlink::MavHeader;
use mavlink::dialects::common::MavMessage;
use tokio::sync::Notify;

use crate::wire;

/// Datagrams a queue holds before dropping its oldest.
const QUEUE_DATAGRAMS: usize = 4096;

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

#[derive(Default)]
struct Pipe {
    datagrams: Mutex<VecDeque<Vec<u8>>>,
    arrived: Notify,
}

impl Pipe {
    fn push(&self, datagram: Vec<u8>) {
        let mut q = lock(&self.datagrams);
        if q.len() >= QUEUE_DATAGRAMS {
            q.pop_front();
        }
        q.push_back(datagram);
        self.arrived.notify_one();
    }

    fn pop(&self) -> Option<Vec<u8>> {
        lock(&self.datagrams).pop_front()
    }
}

/// The client's end (what `memory://NAME` opens).
pub struct ClientEnd {
    to_autopilot: Arc<Pipe>,
    from_autopilot: Arc<Pipe>,
    /// Frames of a datagram not yet handed out.
    pending: Mutex<VecDeque<(MavHeader, MavMessage)>>,
}

impl ClientEnd {
    /// The next frame from the autopilot.
    pub async fn recv(&self) -> (MavHeader, MavMessage) {
        loop {
            let arrived = self.from_autopilot.arrived.notified();
            if let Some(frame) = lock(&self.pending).pop_front() {
                return frame;
            }
            if let Some(datagram) = self.from_autopilot.pop() {
                lock(&self.pending).extend(wire::decode(&datagram).frames);
                continue;
            }
            arrived.await;
        }
    }

    /// Sends one frame to the autopilot.
    pub fn send(&self, header: MavHeader, msg: &MavMessage) -> usize {
        let datagram = wire::encode(header, msg);
        let n = datagram.len();
        self.to_autopilot.push(datagram);
        n
    }
}

/// The autopilot's end, driven by the host without waiting.
pub struct AutopilotEnd {
    to_client: Arc<Pipe>,
    from_client: Arc<Pipe>,
}

impl std::fmt::Debug for AutopilotEnd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AutopilotEnd").finish_non_exhaustive()
    }
}

impl AutopilotEnd {
    /// The datagrams the client sent since the last call.
    pub fn take_incoming(&self) -> Vec<Vec<u8>> {
        std::iter::from_fn(|| self.from_client.pop()).collect()
    }

    /// Sends a datagram to the client.
    pub fn send(&self, datagram: Vec<u8>) {
        self.to_client.push(datagram);
    }
}

static REGISTRY: Mutex<BTreeMap<String, ClientEnd>> = Mutex::new(BTreeMap::new());

/// Registers a link named `name` (replacing one not yet opened) and returns the autopilot's end;
/// `memory://NAME` opens the client's end, once.
pub fn register(name: &str) -> AutopilotEnd {
    let (to_autopilot, from_autopilot) = (Arc::new(Pipe::default()), Arc::new(Pipe::default()));
    let client = ClientEnd {
        to_autopilot: to_autopilot.clone(),
        from_autopilot: from_autopilot.clone(),
        pending: Mutex::new(VecDeque::new()),
    };
    lock(&REGISTRY).insert(name.to_string(), client);
    AutopilotEnd { to_client: from_autopilot, from_client: to_autopilot }
}

/// Takes the client's end registered as `name`.
pub(crate) fn open(name: &str) -> Option<ClientEnd> {
    lock(&REGISTRY).remove(name)
}

#[cfg(test)]
mod tests {
    use mavlink::dialects::common::HEARTBEAT_DATA;

    use super::*;

    #[tokio::test(flavor = "current_thread", start_paused = true)]
    async fn frames_cross_both_ways_and_a_name_opens_once() {
        let autopilot = register("test-link");
        let client = open("test-link").unwrap();
        assert!(open("test-link").is_none(), "opened once");
        let header = MavHeader { system_id: 1, component_id: 1, sequence: 7 };
        let beat = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
        autopilot.send(wire::encode(header, &beat));
        let (h, m) = client.recv().await;
        assert_eq!((h.sequence, m), (7, beat.clone()));
        client.send(MavHeader { system_id: 1, component_id: 191, sequence: 1 }, &beat);
        let incoming = autopilot.take_incoming();
        assert_eq!(incoming.len(), 1);
        assert_eq!(wire::decode(&incoming[0]).frames[0].0.component_id, 191);
        assert!(autopilot.take_incoming().is_empty());
    }
}
