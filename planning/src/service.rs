//! The planner service: RRT* and the simplifier under a budget in a mirror of the drone's map
//! ([`uav_autonomy::plan::in_map`]), then a quintic trajectory, answered on
//! `uav/<id>/plan/onboard` by the drone and on `plan/ground` by a ground station ([`PlanService`])
//! with a larger budget: the same code on both sides.

use nalgebra::Point3;
use uav_autonomy::plan::env::UnknownPolicy;
use uav_autonomy::plan::in_map::{PlanOutcome, PlanSettings, plan_in_map};
use uav_autonomy::plan::trajectory::{Heading, Limits, Trajectory};
use uav_autonomy::plan::{Problem, Status, path_length};
use uav_autonomy::world::Bounds;
use uav_protocol::clock::StampNs;
use uav_protocol::host::ZenohHost;
use uav_protocol::keys::{self, Id};
use uav_protocol::msg::{self, Header, PlanReply, PlanRequest, PlanStatus, Point, TrajectorySegment};
use uav_protocol::node::QueryResult;
use uav_protocol::{
    Answer, BusError, Computed, Envelope, Input, Node, NodeContext, Outbox, Reply, RequestId,
};

use crate::mirror::MapMirror;

fn wire_status(s: Status) -> PlanStatus {
    match s {
        Status::Exact => PlanStatus::Exact,
        Status::Approximate => PlanStatus::Approximate,
        Status::Timeout => PlanStatus::Timeout,
        Status::InvalidStart => PlanStatus::InvalidStart,
        Status::InvalidGoal => PlanStatus::InvalidGoal,
        Status::NoSolution => PlanStatus::NoSolution,
    }
}

fn point(p: &Point3<f64>) -> Point {
    Point { x: p.x, y: p.y, z: p.z }
}

/// A trajectory's segments as a plan reply carries them.
pub fn segments_msg(trajectory: &Trajectory) -> Vec<TrajectorySegment> {
    trajectory
        .segments
        .iter()
        .map(|s| TrajectorySegment {
            duration_s: s.duration_s,
            x: s.axes[0].c,
            y: s.axes[1].c,
            z: s.axes[2].c,
            yaw: s.yaw.c,
        })
        .collect()
}

/// The reply to a request: the path, and its trajectory at the requested cruise speed with the
/// heading along the path.
pub fn reply(
    request: &PlanRequest,
    outcome: &PlanOutcome,
    map_version: u64,
    host: &str,
    stamp_ns: u64,
) -> PlanReply {
    let limits = Limits::cruising(request.cruise_speed_m_s);
    let start_yaw = request.start_velocity.y.atan2(request.start_velocity.x);
    let trajectory = if outcome.path.len() >= 2 {
        segments_msg(&Trajectory::through(&outcome.path, &limits, Heading::AlongPath, start_yaw))
    } else {
        Vec::new()
    };
    PlanReply {
        header: Header::new(stamp_ns, "world"),
        request_id: request.request_id,
        status: wire_status(outcome.solution.status),
        path: outcome.path.iter().map(point).collect(),
        trajectory,
        cost_m: if outcome.path.is_empty() { f64::INFINITY } else { path_length(&outcome.path) },
        map_version,
        planner_host: host.to_string(),
        compute_time_ms: outcome.time_ms,
        iterations: outcome.solution.iterations,
    }
}

/// The problem of a request, or why it is refused (non-finite numbers).
pub fn problem_of(request: &PlanRequest) -> Result<Problem, String> {
    let p = |q: &Point| Point3::new(q.x, q.y, q.z);
    let (start, goal) = (p(&request.start), p(&request.goal));
    if !start.iter().chain(goal.iter()).all(|c| c.is_finite()) {
        return Err("start or goal is not finite".into());
    }
    if !(request.radius_m.is_finite() && request.radius_m >= 0.0 && request.radius_m < 5.0) {
        return Err(format!("radius {} m is not in [0, 5)", request.radius_m));
    }
    Ok(Problem { start, goal, goal_tolerance_m: request.goal_tolerance_m.clamp(0.01, 5.0) })
}

/// The volume to plan in: the planner's `own` bounds within the requester's flight volume when it
/// gave one (a ground planner serving several drones knows each one's area only from its requests).
pub fn bounds_of(own: &Bounds, request: &PlanRequest) -> Result<Bounds, String> {
    let (lo, hi) = (&request.bounds_min, &request.bounds_max);
    let (lo, hi) = ([lo.x, lo.y, lo.z], [hi.x, hi.y, hi.z]);
    if lo.iter().chain(&hi).all(|&c| c == 0.0) {
        return Ok(*own);
    }
    if !lo.iter().chain(&hi).all(|c| c.is_finite()) {
        return Err("the flight volume is not finite".into());
    }
    let mut b = *own;
    for i in 0..3 {
        b.min[i] = b.min[i].max(lo[i]);
        b.max[i] = b.max[i].min(hi[i]);
        if b.max[i] <= b.min[i] {
            return Err(format!("the flight volume {lo:?}..{hi:?} is outside this planner's {own:?}"));
        }
    }
    Ok(b)
}

/// The longest budget a request may ask for, ms (before the service's factor): a plan that
/// takes longer has the drone hovering for it, and an unbounded one (2^32 ms) would hold the
/// planner for weeks.
pub const MAX_BUDGET_MS: u32 = 10_000;

/// A request made ready to plan: the problem, the volume and the settings.
#[derive(Debug, Clone, PartialEq)]
pub struct Job {
    /// Start, goal and tolerance.
    pub problem: Problem,
    /// The volume to plan in.
    pub bounds: Bounds,
    /// Radius, budget, seed.
    pub settings: PlanSettings,
}

impl Job {
    /// Plans in `map`, unknown space as `unknown` says.
    pub fn run(
        self,
        map: std::sync::Arc<uav_autonomy::map::OccupancyMap>,
        unknown: UnknownPolicy,
    ) -> PlanOutcome {
        plan_in_map(map, self.bounds, unknown, &self.problem, &self.settings)
    }
}

/// The planner node of one drone: it keeps its mirror following the drone's map from
/// `uav/<id>/map` (a snapshot first) and answers the service's key against it, unknown space as
/// the service says, inside its volume. Each plan is work the host runs off the async threads.
pub struct PlannerNode {
    id: Id,
    bounds: Bounds,
    mirror: MapMirror,
    service: PlanService,
    deterministic: bool,
}

/// The token of the mirror's snapshot requests (work tokens are request ids).
const SNAPSHOT: u64 = 0;

/// What a plan's work gives back: the request, the map version it planned in, the outcome.
type Planned = (PlanRequest, u64, PlanOutcome);

impl PlannerNode {
    /// The node for drone `id` in `bounds`, with budgets counted in checks when `deterministic`
    /// (a lockstep run).
    pub fn new(id: Id, bounds: Bounds, mirror: MapMirror, service: PlanService, deterministic: bool) -> Self {
        Self { id, bounds, mirror, service, deterministic }
    }
}

impl Node for PlannerNode {
    fn name(&self) -> &'static str {
        "planner"
    }

    fn inputs(&self) -> Vec<Input> {
        vec![Input::of(&keys::map_delta(&self.id))]
    }

    fn services(&self) -> Vec<String> {
        vec![self.service.key.as_str().to_string()]
    }

    fn period_ns(&self) -> Option<u64> {
        None
    }

    fn on_message(&mut self, now_ns: StampNs, envelope: &Envelope, out: &mut Outbox) {
        match envelope.decode::<msg::MapDelta>() {
            Ok(delta) => self.mirror.follow_in(&delta, &self.id, now_ns, SNAPSHOT, out),
            Err(e) => uav_protocol::bus::note_malformed(&envelope.key, &e),
        }
    }

    fn on_reply(&mut self, _now_ns: StampNs, token: u64, reply: QueryResult, _out: &mut Outbox) {
        if token == SNAPSHOT {
            self.mirror.on_snapshot(reply);
        }
    }

    fn on_query(&mut self, _now_ns: StampNs, request: &Envelope, id: RequestId, out: &mut Outbox) -> Answer {
        let req = match request.decode::<PlanRequest>() {
            Ok(r) => r,
            Err(e) => {
                uav_protocol::bus::note_malformed(&request.key, &e);
                return Answer::Refuse(format!("not a plan request: {e}"));
            }
        };
        let job = match self.service.job(&self.bounds, &req, self.deterministic) {
            Ok(job) => job,
            Err(reason) => return Answer::Refuse(reason),
        };
        let (map, unknown) = (self.mirror.map().clone(), self.service.unknown);
        let version = map.version();
        out.compute(id, move || -> Planned { (req, version, job.run(map, unknown)) });
        Answer::Later
    }

    fn on_computed(&mut self, now_ns: StampNs, token: u64, result: Computed, out: &mut Outbox) {
        let answer = result.take::<Planned>().map_err(|e| format!("planning failed: {e}")).and_then(
            |(req, version, o)| Reply::encode(&reply(&req, &o, version, &self.service.host, now_ns)),
        );
        out.answer(token, answer);
    }
}

/// Runs a [`PlannerNode`] for drone `id` on its own host until `shutdown` (a ground station's
/// planner, a bench's).
pub async fn run(
    ctx: NodeContext,
    bounds: Bounds,
    mirror: MapMirror,
    service: PlanService,
) -> Result<(), BusError> {
    let NodeContext { id, bus, clock, shutdown } = ctx;
    let deterministic = clock.is_lockstep();
    let mut host = ZenohHost::new(bus, clock);
    host.add(Box::new(PlannerNode::new(id, bounds, mirror, service, deterministic)));
    host.run(shutdown).await
}

/// Which planning service a planner node answers.
#[derive(Debug, Clone)]
pub struct PlanService {
    /// The service key (`uav/<id>/plan/onboard` or `plan/ground`).
    pub key: keys::ServiceKey<PlanRequest, PlanReply>,
    /// Where its replies say they were computed (`onboard`, `ground/<gid>`).
    pub host: String,
    /// Each request's budget is multiplied by this (the ground has the larger computer).
    pub budget_factor: f64,
    /// How it treats the map's unknown space.
    pub unknown: UnknownPolicy,
}

impl PlanService {
    /// The job of `request` inside this planner's `own` volume (budgets counted in checks when
    /// `deterministic`), or why it is refused: non-finite numbers, a volume outside its own, a
    /// budget over [`MAX_BUDGET_MS`].
    pub fn job(&self, own: &Bounds, request: &PlanRequest, deterministic: bool) -> Result<Job, String> {
        let problem = problem_of(request)?;
        let bounds = bounds_of(own, request)?;
        if request.budget_ms > MAX_BUDGET_MS {
            return Err(format!(
                "a budget of {} ms is over the {MAX_BUDGET_MS} ms a plan may take",
                request.budget_ms
            ));
        }
        let settings = PlanSettings {
            radius_m: request.radius_m,
            margin_m: 0.0,
            budget_ms: f64::from(request.budget_ms) * self.budget_factor,
            seed: request.seed,
            simplify: true,
            resolution_m: 0.05,
            deterministic,
        };
        Ok(Job { problem, bounds, settings })
    }

    /// The drone's own planner for drone `id`.
    pub fn onboard(id: &Id) -> Self {
        Self {
            key: keys::plan_onboard(id),
            host: "onboard".into(),
            budget_factor: 1.0,
            unknown: UnknownPolicy::Free,
        }
    }

    /// Ground station `gid`'s planner for drone `id`, with `budget_factor` times the budget.
    pub fn ground(id: &Id, gid: &str, budget_factor: f64) -> Self {
        Self {
            key: keys::plan_ground(id),
            host: format!("ground/{gid}"),
            budget_factor,
            unknown: UnknownPolicy::Free,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_request_narrows_the_volume_to_the_requesters_area() {
        let own = Bounds { min: [0.0, 0.0, 0.0], max: [20.0, 10.0, 4.0] };
        let at = |x: f64, y: f64, z: f64| Point { x, y, z };
        let mut req = PlanRequest::default();
        assert_eq!(bounds_of(&own, &req), Ok(own), "none given");
        (req.bounds_min, req.bounds_max) = (at(8.9, -1.0, 0.0), at(20.0, 10.0, 9.0));
        assert_eq!(bounds_of(&own, &req), Ok(Bounds { min: [8.9, 0.0, 0.0], max: [20.0, 10.0, 4.0] }));
        (req.bounds_min, req.bounds_max) = (at(30.0, 0.0, 0.0), at(40.0, 10.0, 4.0));
        assert!(bounds_of(&own, &req).unwrap_err().contains("outside"));
        req.bounds_max.x = f64::NAN;
        assert!(bounds_of(&own, &req).unwrap_err().contains("finite"));
    }

    #[test]
    fn a_job_carries_the_request_scaled_by_the_service_and_refuses_what_it_cannot_plan() {
        let own = Bounds { min: [0.0, 0.0, 0.0], max: [20.0, 10.0, 4.0] };
        let id = Id::new("1").unwrap();
        let mut req = PlanRequest {
            start: Point { x: 1.0, y: 1.0, z: 1.5 },
            goal: Point { x: 5.0, y: 2.0, z: 1.5 },
            radius_m: 0.45,
            budget_ms: 300,
            seed: 9,
            ..PlanRequest::default()
        };
        let job = PlanService::ground(&id, "g", 4.0).job(&own, &req, true).unwrap();
        assert_eq!((job.settings.budget_ms, job.settings.seed, job.settings.radius_m), (1_200.0, 9, 0.45));
        assert!(job.settings.deterministic && job.bounds == own);
        assert_eq!(job.problem.goal, Point3::new(5.0, 2.0, 1.5));
        let onboard = PlanService::onboard(&id);
        req.budget_ms = u32::MAX;
        assert!(onboard.job(&own, &req, false).unwrap_err().contains("budget"), "2^32 ms");
        req.budget_ms = MAX_BUDGET_MS;
        assert!(onboard.job(&own, &req, false).is_ok());
        req.goal.z = f64::INFINITY;
        assert!(onboard.job(&own, &req, false).unwrap_err().contains("finite"));
    }
}
