//! One simulated drone: body (dynamics, battery), estimator, autopilot and its MAVLink instances, and
//! the collision ground truth against the world.

use mavlink::dialects::common::{MavMessage, SETUP_SIGNING_DATA};
use nalgebra::{Point3, Vector3};
use rand_chacha::ChaCha8Rng;
use uav_autonomy::world::World;
use uav_protocol::StampNs;

use crate::battery::Battery;
use crate::estimator::{Estimator, EstimatorParams};
use crate::faults::FaultKind;
use crate::net::{Impairment, Instance};
use crate::px4::{Profile, Px4, Sensors};
use crate::vehicle::{GRAVITY_M_S2, Vehicle, VehicleParams};

/// A contact that started this step.
#[derive(Debug, Clone, PartialEq)]
pub struct Contact {
    /// `floor`, `bounds` or the box's name.
    pub obstacle: String,
    /// Where the vehicle was.
    pub position: Vector3<f64>,
    /// How deep the vehicle's shape went in, m.
    pub penetration_m: f64,
}

/// A simulated drone.
#[derive(Debug)]
pub struct Craft {
    /// Index in the simulation (PX4 instance number).
    pub index: u8,
    /// Dynamics and truth.
    pub vehicle: Vehicle,
    /// The estimate PX4 reports.
    pub estimator: Estimator,
    /// Battery.
    pub battery: Battery,
    /// The autopilot.
    pub px4: Px4,
    /// MAVLink instances (onboard first, then the GCS one if enabled).
    pub links: Vec<Instance>,
    /// Collision radius, m.
    pub radius_m: f64,
    /// Contacts counted so far.
    pub collisions: u64,
    /// An injected gust: extra wind until a time.
    pub gust: Option<(StampNs, Vector3<f64>)>,
    /// The parameter revision the vehicle's limits were last taken from.
    limits_revision: Option<u64>,
    touching: Vec<String>,
}

/// Impact speed above which touching the floor counts as a collision, m/s (a landing touches down
/// at MPC_LAND_SPEED, 0.7 m/s).
const FLOOR_IMPACT_M_S: f64 = 1.2;

impl Craft {
    /// A drone at rest at `spawn` (world frame).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        index: u8,
        profile: Profile,
        spawn: Vector3<f64>,
        yaw_rad: f64,
        params: VehicleParams,
        estimator: EstimatorParams,
        battery: Battery,
        rng: ChaCha8Rng,
        links: Vec<Instance>,
        radius_m: f64,
    ) -> Self {
        let vehicle = Vehicle::new(params, spawn, yaw_rad);
        let estimator = Estimator::new(estimator, rng, &vehicle.state);
        let px4 = Px4::new(index + 1, profile, &estimator.latest().0);
        Self {
            index,
            vehicle,
            estimator,
            battery,
            px4,
            links,
            radius_m,
            collisions: 0,
            gust: None,
            limits_revision: None,
            touching: Vec::new(),
        }
    }

    /// Starts a fault on this vehicle (world faults are the simulation's).
    pub fn apply(&mut self, now_ns: StampNs, fault: &FaultKind) {
        let impair = |links: &mut Vec<Instance>, impairment: Impairment| {
            for link in links {
                link.impairment = Some(impairment);
            }
        };
        match fault {
            FaultKind::EstimateFreeze { duration_ns } => self.estimator.freeze(now_ns + duration_ns),
            FaultKind::EstimateJump { offset_m } => self.estimator.jump(Vector3::from(*offset_m)),
            FaultKind::MavlinkLoss { duration_ns, probability } => impair(
                &mut self.links,
                Impairment { until_ns: now_ns + duration_ns, loss_probability: *probability, latency_ns: 0 },
            ),
            FaultKind::MavlinkLatency { duration_ns, latency_ns } => impair(
                &mut self.links,
                Impairment { until_ns: now_ns + duration_ns, loss_probability: 0.0, latency_ns: *latency_ns },
            ),
            FaultKind::Gust { duration_ns, wind_m_s } => {
                self.gust = Some((now_ns + duration_ns, Vector3::from(*wind_m_s)));
            }
            FaultKind::LowBattery { remaining } => self.battery.set_remaining(*remaining),
            // World and camera faults belong to the simulation.
            FaultKind::Obstacle(_) | FaultKind::CameraDropout { .. } => {}
        }
    }

    /// One step of `dt_s` ending at `now_ns`: MAVLink in, autopilot, physics, estimator, streams out.
    /// Returns the contacts that started.
    pub fn step(
        &mut self,
        now_ns: StampNs,
        dt_s: f64,
        world: &World,
        wind_m_s: &Vector3<f64>,
        others: &[(u8, Vector3<f64>)],
    ) -> Vec<Contact> {
        let ceiling_m = world.bounds.max[2] - self.radius_m - 0.2;
        let (estimate, stamp) = self.estimator.latest();
        let sensors = Sensors::of(
            &estimate,
            stamp,
            &self.vehicle.state,
            &self.battery,
            self.estimator.reset_counter,
            ceiling_m,
        );
        let mut setups = Vec::new();
        for link in &mut self.links {
            for (header, msg) in link.receive(now_ns) {
                if let MavMessage::SETUP_SIGNING(setup) = &msg {
                    setups.push(setup.clone());
                    continue;
                }
                let replies = self.px4.handle(now_ns, &header, &msg, &mut link.streams, &sensors);
                for reply in &replies {
                    link.send(now_ns, self.px4.sysid(), reply);
                }
            }
        }
        for setup in setups {
            setup_signing(&mut self.links, &self.px4, &setup);
        }
        let target = self.px4.update(now_ns, dt_s, &sensors);
        // The controller's limits follow PX4's parameters, re-read only when one changed.
        if self.limits_revision != Some(self.px4.params.revision()) {
            self.limits_revision = Some(self.px4.params.revision());
            self.px4.apply_limits(&mut self.vehicle.params);
        }
        let gust = self.gust.filter(|(until, _)| now_ns < *until).map_or_else(Vector3::zeros, |(_, w)| w);
        let control = *self.estimator.control();
        self.vehicle.step(dt_s, target.as_ref(), &control, &(wind_m_s + gust));
        let thrust_ratio = self.vehicle.state.thrust_m_s2 / GRAVITY_M_S2;
        self.battery.drain(dt_s, if self.px4.armed() { thrust_ratio } else { 0.0 });
        if let Some(external) = self.px4.external_vision(now_ns) {
            self.estimator.fuse_external(&external, &self.vehicle.state, dt_s);
        }
        let fresh = self.estimator.update(now_ns, dt_s, &self.vehicle.state);
        self.emit(now_ns, fresh, ceiling_m);
        self.contacts(world, others)
    }

    fn emit(&mut self, now_ns: StampNs, fresh: bool, ceiling_m: f64) {
        let (estimate, stamp) = self.estimator.latest();
        let broadcast = self.px4.take_broadcast();
        let sysid = self.px4.sysid();
        let sensors = Sensors::of(
            &estimate,
            stamp,
            &self.vehicle.state,
            &self.battery,
            self.estimator.reset_counter,
            ceiling_m,
        );
        for link in &mut self.links {
            link.flush(now_ns);
            for msg in &broadcast {
                link.send(now_ns, sysid, msg);
            }
            for id in link.streams.due(now_ns) {
                // Estimate streams are sent on update only (LOCAL_POSITION_NED.hpp): a frozen
                // estimate falls silent.
                if !fresh && ESTIMATE_STREAMS.contains(&id) {
                    continue;
                }
                if let Some(msg) = self.px4.build(id, now_ns, &sensors) {
                    link.send(now_ns, sysid, &msg);
                }
            }
        }
    }

    /// Contacts of the vehicle's sphere with boxes, the bounds, the other vehicles (`others`: index
    /// and position, all of the same radius; named by their drone id, `uav/2`) and (hard) with the
    /// floor; each contact is reported once when it starts.
    fn contacts(&mut self, world: &World, others: &[(u8, Vector3<f64>)]) -> Vec<Contact> {
        let p = self.vehicle.state.position;
        let point = Point3::from(p);
        let mut now_touching = Vec::new();
        let mut depth = Vec::new();
        for b in &world.boxes {
            let d = b.signed_distance(&point);
            if d < self.radius_m {
                now_touching.push(b.name.clone());
                depth.push(self.radius_m - d);
            }
        }
        for (index, q) in others.iter().filter(|(i, _)| *i != self.index) {
            let d = (q - p).norm();
            if d < 2.0 * self.radius_m {
                now_touching.push(format!("uav/{}", crate::vehicle_id(*index)));
                depth.push(2.0 * self.radius_m - d);
            }
        }
        let lo = Vector3::from(world.bounds.min);
        let hi = Vector3::from(world.bounds.max);
        let outside = (0..2)
            .map(|i| (lo[i] + self.radius_m - p[i]).max(p[i] - (hi[i] - self.radius_m)))
            .fold(p.z + self.radius_m - hi.z, f64::max);
        if outside > 0.0 {
            now_touching.push("bounds".into());
            depth.push(outside);
        }
        if self.vehicle.impact_speed_m_s() > FLOOR_IMPACT_M_S {
            now_touching.push("floor".into());
            depth.push(0.0);
        }
        let mut started = Vec::new();
        for (name, d) in now_touching.iter().zip(depth) {
            if !self.touching.contains(name) {
                self.collisions += 1;
                started.push(Contact { obstacle: name.clone(), position: p, penetration_m: d });
            }
        }
        // The floor contact is an impact, not a state: forget it at once.
        now_touching.retain(|n| n != "floor");
        self.touching = now_touching;
        started
    }
}

/// Streams carrying the estimate.
const ESTIMATE_STREAMS: [u32; 5] = [
    crate::px4::streams::id::LOCAL_POSITION_NED,
    crate::px4::streams::id::ODOMETRY,
    crate::px4::streams::id::ATTITUDE,
    crate::px4::streams::id::ATTITUDE_QUATERNION,
    crate::px4::streams::id::GLOBAL_POSITION_INT,
];

/// SETUP_SIGNING, on whichever of `links` it came: the key (or signing off) for every link, as PX4.
fn setup_signing(links: &mut [Instance], px4: &Px4, setup: &SETUP_SIGNING_DATA) {
    let on = links.iter().any(|l| l.signing_key().is_some());
    let sysid = px4.sysid();
    match crate::px4::signing::setup(setup, sysid, on, px4.armed()) {
        Ok(crate::px4::signing::Setup::Key(key)) => {
            if links.iter().all(|l| l.signing_key() == Some(key)) {
                return;
            }
            for link in links.iter_mut() {
                link.set_signing_key(key);
            }
            tracing::info!("px4[{sysid}]: MAVLink signing on: a key came by SETUP_SIGNING");
        }
        Ok(crate::px4::signing::Setup::Off) => {
            for link in links.iter_mut() {
                link.clear_signing();
            }
            tracing::info!("px4[{sysid}]: MAVLink signing off (SETUP_SIGNING, signed)");
        }
        Err(why) => tracing::warn!("px4[{sysid}]: SETUP_SIGNING refused: {why}"),
    }
}
