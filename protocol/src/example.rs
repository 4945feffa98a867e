//! A small node pair that shows both hosts: a [`Talker`] publishing a pose on a circle at its tick rate
//! and a [`Follower`] that turns each pose into a setpoint one metre above it and serves its count
//! (after work, as a node answers a plan).

use crate::bus::Envelope;
use crate::clock::{NS_PER_S, StampNs, ns_to_secs};
use crate::keys::{self, Id};
use crate::msg::{Header, MissionStatus, Point, Pose, PoseStamped, Setpoint, Vector3};
use crate::node::{Answer, Computed, Input, Node, Outbox, Reply, RequestId};

/// Publishes `uav/<id>/pose` on a 1 m circle, one turn per 10 s.
pub struct Talker {
    id: Id,
    period_ns: u64,
}

impl Talker {
    /// A talker for drone `id` ticking at `rate_hz`.
    pub fn new(id: Id, rate_hz: f64) -> Self {
        Self { id, period_ns: (NS_PER_S as f64 / rate_hz) as u64 }
    }

    /// The pose the talker publishes at `t_ns`.
    pub fn pose_at(t_ns: StampNs) -> Pose {
        let a = std::f64::consts::TAU * ns_to_secs(t_ns) / 10.0;
        Pose { position: Point { x: a.cos(), y: a.sin(), z: 1.5 }, ..Pose::default() }
    }
}

impl Node for Talker {
    fn name(&self) -> &'static str {
        "talker"
    }
    fn period_ns(&self) -> Option<u64> {
        Some(self.period_ns)
    }
    fn on_tick(&mut self, now_ns: StampNs, out: &mut Outbox) {
        let msg = PoseStamped { header: Header::new(now_ns, "world"), pose: Self::pose_at(now_ns) };
        out.publish(&keys::pose(&self.id), &msg);
    }
}

/// Follows `uav/<id>/pose` with setpoints 1 m above it, and answers queries on
/// [`Follower::service_key`] with a `MissionStatus` counting the poses seen.
pub struct Follower {
    id: Id,
    /// Poses received.
    pub seen: u64,
}

impl Follower {
    /// A follower of drone `id`.
    pub fn new(id: Id) -> Self {
        Self { id, seen: 0 }
    }

    /// The service key the follower answers on.
    pub fn service_key(id: &Id) -> String {
        format!("uav/{id}/example/count")
    }
}

impl Node for Follower {
    fn name(&self) -> &'static str {
        "follower"
    }
    fn inputs(&self) -> Vec<Input> {
        vec![Input::of(&keys::pose(&self.id))]
    }
    fn services(&self) -> Vec<String> {
        vec![Self::service_key(&self.id)]
    }
    fn period_ns(&self) -> Option<u64> {
        None
    }
    fn on_message(&mut self, now_ns: StampNs, msg: &Envelope, out: &mut Outbox) {
        let Ok(pose) = msg.decode::<PoseStamped>() else {
            tracing::warn!("follower: undecodable sample on {}", msg.key);
            return;
        };
        self.seen += 1;
        let p = pose.pose.position;
        let setpoint = Setpoint {
            header: Header::new(now_ns, "world"),
            position: Point { x: p.x, y: p.y, z: p.z + 1.0 },
            velocity: Vector3 { x: f64::NAN, y: f64::NAN, z: f64::NAN },
            acceleration: Vector3 { x: f64::NAN, y: f64::NAN, z: f64::NAN },
            yaw_rad: 0.0,
            yaw_rate_rad_s: f64::NAN,
        };
        out.publish(&keys::setpoint(&self.id), &setpoint);
    }
    /// The count is worked out as a [`crate::node::Work`] (standing in for a plan) and answered
    /// when it is done: the way a node answers what takes long to compute.
    fn on_query(&mut self, _now_ns: StampNs, _request: &Envelope, id: RequestId, out: &mut Outbox) -> Answer {
        let seen = self.seen;
        out.compute(id, move || u32::try_from(seen).unwrap_or(u32::MAX));
        Answer::Later
    }
    fn on_computed(&mut self, now_ns: StampNs, token: u64, result: Computed, out: &mut Outbox) {
        let answer = result.take::<u32>().and_then(|count| {
            let status = MissionStatus {
                header: Header::new(now_ns, ""),
                exploration_points_reached: count,
                ..MissionStatus::default()
            };
            Reply::encode(&status)
        });
        out.answer(token, answer);
    }
}
