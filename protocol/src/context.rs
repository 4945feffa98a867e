//! What every task-style node receives from the process that hosts it.

use tokio::sync::watch;

use crate::bus::Bus;
use crate::clock::Clock;
use crate::keys::Id;

/// Who the node works for and what it works with: its drone's id, the bus, the clock, and the
/// signal to stop. One struct instead of the same four positional arguments on every node.
#[derive(Clone)]
pub struct NodeContext {
    /// The drone the node belongs to.
    pub id: Id,
    /// The bus it speaks on.
    pub bus: Bus,
    /// Its time (real, simulated, or lockstep).
    pub clock: Clock,
    /// Turns true when the node must stop.
    pub shutdown: watch::Receiver<bool>,
}

impl NodeContext {
    /// The context for drone `id`.
    pub fn new(id: Id, bus: Bus, clock: Clock, shutdown: watch::Receiver<bool>) -> Self {
        Self { id, bus, clock, shutdown }
    }
}
