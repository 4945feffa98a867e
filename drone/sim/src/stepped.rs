//! The simulation and a PX4 client stepped together in one thread: the client's MAVLink goes to the
//! vehicle's in-memory link and back within each physics step, with no sockets, no clock but the
//! simulation's and no sleeping. The same seed gives the same flight, bit for bit, far faster than
//! real time. (Whole missions run deterministically otherwise: the drone's fc node opens a
//! `memory://` link to the vehicle, see `uav_e2e::lockstep`; this pairs the simulator with the bare
//! client, for tests of the two alone.)

use uav_autonomy::world::World;
use uav_fc::client::{ClientConfig, FcClient};
use uav_fc::wire;
use uav_protocol::StampNs;

use crate::config::SimConfig;
use crate::{SimError, Simulation};

/// A simulation with the client of vehicle 0.
#[derive(Debug)]
pub struct SteppedFlight {
    /// The simulation (vehicle 0's onboard link in memory).
    pub sim: Simulation,
    /// The client flying vehicle 0.
    pub client: FcClient,
}

impl SteppedFlight {
    /// The world and configuration of `config`, with an in-memory link to vehicle 0.
    pub fn new(world: World, config: &SimConfig, client: ClientConfig) -> Result<Self, SimError> {
        Ok(Self { sim: Simulation::in_memory(world, config)?, client: FcClient::new(client) })
    }

    /// Simulated time, ns.
    pub fn now_ns(&self) -> StampNs {
        self.sim.now_ns()
    }

    /// One step: the client's messages in, physics and autopilot, the autopilot's messages out.
    pub fn step(&mut self) {
        let now = self.sim.now_ns();
        let header = self.client.header();
        let link = &mut self.sim.crafts[0].links[0];
        for (sequence, msg) in self.client.poll(now).iter().enumerate() {
            let header = mavlink::MavHeader { sequence: sequence as u8, ..header };
            link.push_incoming(wire::encode(header, msg));
        }
        self.sim.step();
        let now = self.sim.now_ns();
        for datagram in self.sim.crafts[0].links[0].take_outgoing() {
            for (header, msg) in wire::decode(&datagram).frames {
                self.client.on_message(now, &header, &msg);
            }
        }
    }

    /// Steps for `seconds` of simulated time, calling `each` after every step.
    pub fn run_for(&mut self, seconds: f64, mut each: impl FnMut(&mut Self)) {
        let end = self.now_ns() + uav_protocol::clock::secs_to_ns(seconds);
        while self.now_ns() < end {
            self.step();
            each(self);
        }
    }
}
