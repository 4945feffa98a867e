//! A simulation running in-process for tests of its clients (this crate's, the drone's): paced
//! against the wall clock, feeding a simulated [`Clock`], exposing the truth.

use std::time::Duration;

use nalgebra::Vector3;
use tokio::sync::watch;
use uav_protocol::Clock;
use uav_protocol::clock::NS_PER_S;

use crate::{MAX_STEPS_PER_BATCH, Pacer, Simulation};

/// What tests read of vehicle 0's truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Truth {
    /// True position, m.
    pub position: Vector3<f64>,
    /// Collisions so far.
    pub collisions: u64,
    /// Armed, as the simulated PX4 sees it.
    pub armed: bool,
    /// Simulated time, ns.
    pub now_ns: u64,
}

/// A running simulation.
#[derive(Debug)]
pub struct Paced {
    /// The simulation's time.
    pub clock: Clock,
    /// Vehicle 0's truth after every step.
    pub truth: watch::Receiver<Truth>,
    stop: watch::Sender<bool>,
    task: tokio::task::JoinHandle<Simulation>,
}

fn truth(sim: &Simulation) -> Truth {
    let c = &sim.crafts[0];
    Truth {
        position: c.vehicle.state.position,
        collisions: c.collisions,
        armed: c.px4.armed(),
        now_ns: sim.now_ns(),
    }
}

/// Runs `sim` at `speed` times real time, for at most `limit_s` simulated seconds.
pub fn spawn(mut sim: Simulation, speed: f64, limit_s: f64) -> Paced {
    let (clock, feed) = Clock::follower();
    let (truth_tx, truth_rx) = watch::channel(truth(&sim));
    let (stop, stop_rx) = watch::channel(false);
    let limit_ns = (limit_s * NS_PER_S as f64) as u64;
    let task = tokio::spawn(async move {
        let pacer = Pacer::new(speed);
        while !*stop_rx.borrow() && sim.now_ns() < limit_ns {
            let allowed = pacer.allowed_ns();
            let mut batch = 0;
            while sim.now_ns() < allowed && batch < MAX_STEPS_PER_BATCH {
                batch += 1;
                sim.step();
                feed.set(sim.now_ns());
                truth_tx.send_replace(truth(&sim));
            }
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
        sim
    });
    Paced { clock, truth: truth_rx, stop, task }
}

impl Paced {
    /// The latest truth.
    pub fn now(&self) -> Truth {
        *self.truth.borrow()
    }

    /// Stops the simulation and returns it.
    pub async fn stop(self) -> Simulation {
        self.stop.send_replace(true);
        match self.task.await {
            Ok(sim) => sim,
            Err(e) => std::panic::resume_unwind(e.into_panic()),
        }
    }
}
