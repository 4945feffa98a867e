//! The navigator: the executive's "fly to" behaviour. It asks the planner for a path (the onboard
//! service, or whichever the request is sent to), flies the trajectory by streaming its setpoints
//! to the fc node, and re-validates the part still ahead against its own mirror of the map at every
//! delta. When the map shows the way blocked it requests a replan from where it is with the shorter
//! budget; if none arrives in time it stops and holds, and reports it. It does not plan or fly on a
//! map that has stopped following the drone (its newest depth frame too old: a camera or mapping
//! node that stopped): it hovers until the map follows again, then replans from there.

use std::time::Duration;

use nalgebra::Point3;
use uav_autonomy::map::MapParams;
use uav_autonomy::plan::env::{DroneShape, Environment, UnknownPolicy, Validity};
use uav_autonomy::plan::trajectory::{Heading, Limits, Quintic, Sample, Segment, Trajectory};
use uav_autonomy::world::Bounds;
use uav_fc::frames::wrap_pi;
use uav_protocol::bus::{Publisher, Subscriber};
use uav_protocol::clock::{NS_PER_S, secs_to_ns};
use uav_protocol::keys::{self, Id};
use uav_protocol::msg::{self, Header, PlanReply, PlanRequest, PlanStatus, Point, PoseStamped, Setpoint};
use uav_protocol::{Bus, BusError, Clock};

use super::seen_ahead::{SeenReport, unseen_ahead};
pub use through::Passed;

mod through;
use uav_planning::mirror::MapMirror;
use uav_planning::offload::{OffloadConfig, OffloadPolicy};

/// After a trajectory's end, this long short of the goal means flying on from the pose, s.
const LATE_S: f64 = 5.0;
/// Times it flies on that way before giving up.
const MAX_LATE_REPLANS: u32 = 3;
/// Turning in place, rad/s (PX4's default MPC_YAWRAUTO_MAX is 45 deg/s).
const YAW_RATE_RAD_S: f64 = 0.6;
/// A turn is done within this of the heading asked, rad (3 deg).
const YAW_TOLERANCE_RAD: f64 = 0.052;
/// How long beyond its own time a turn may take, s.
const TURN_PATIENCE_S: f64 = 8.0;
/// How long it hovers for a map that has stopped following the drone before the flight fails, s.
const MAP_PATIENCE_S: f64 = 20.0;
/// A flight that has come no nearer its goal for this long fails, s (holds and waits for the map
/// excluded): a plan that is blocked as soon as it is flown, again and again, must end.
const NO_PROGRESS_S: f64 = 60.0;
/// Nearer the goal by this much is progress, m.
const PROGRESS_M: f64 = 0.25;
/// Replans in a row without progress before the flight fails.
const MAX_STALLED_REPLANS: u32 = 12;

/// The planner ends a path this near a goal the map shows a little too near an obstacle, m
/// (`in_map::GOAL_REPAIR_M`).
const GOAL_REPAIR_M: f64 = uav_autonomy::plan::in_map::GOAL_REPAIR_M + 0.01;
/// A trajectory starting inside the drone's margin may come this much nearer an obstacle while it
/// steps out, m (the estimate's jitter), and no more.
const DEEPER_M: f64 = 0.02;
/// Rings and points of [`Navigator::seen_free_near`]'s search, m apart.
const SEEN_STEP_M: f64 = 0.1;
/// Unseen space this far off the heading is outside the depth camera's view (its 43.5 deg half
/// field of view, less a margin): the drone turns to look before it waits, rad.
const LOOK_OFF_HEADING_RAD: f64 = 0.61;
/// Stopped short of unseen space, it waits this long for the map to see it, s (depth frames come
/// at 15 Hz, map deltas at 5 Hz).
const SEE_WAIT_S: f64 = 1.0;
/// An unseen point this near one it already stopped and looked at is flown into: the camera
/// cannot see it from here (below or above its view), and stopping again would not either, m.
const LOOKED_NEAR_M: f64 = 0.3;
/// Points kept of those it looked at (and flew on into), per flight.
const LOOKED_KEPT: usize = 64;

/// How the navigator flies.
#[derive(Debug, Clone, PartialEq)]
pub struct NavConfig {
    /// Drone sphere radius plus margin the planner uses, m.
    pub radius_m: f64,
    /// Cruise speed, m/s.
    pub cruise_m_s: f64,
    /// First plan's budget, ms.
    pub budget_ms: u32,
    /// Replan budget, ms (shorter: the drone is waiting).
    pub replan_budget_ms: u32,
    /// Setpoint rate, Hz.
    pub rate_hz: f64,
    /// Arrived within this of the goal, m.
    pub arrive_m: f64,
    /// The trajectory ahead is re-checked this far at each map delta, s (infinite: all that remains).
    pub lookahead_s: f64,
    /// The map is stale when its newest integrated depth frame is older than this, s: the drone
    /// does not fly on it (it hovers until the map follows again, at most [`MAP_PATIENCE_S`]).
    pub map_stale_s: f64,
    /// When plans are computed on the ground.
    pub offload: OffloadConfig,
}

impl Default for NavConfig {
    fn default() -> Self {
        Self {
            // The simulated drone's 0.35 m plus 0.1 m: unseen corners of the map count as free, and
            // a path planned at the bare radius grazed the plant's low pipe rack.
            radius_m: 0.45,
            cruise_m_s: 0.5,
            budget_ms: 300,
            replan_budget_ms: 150,
            rate_hz: 30.0,
            arrive_m: 0.25,
            lookahead_s: 6.0,
            // Integration lags by its queue (two frames) and deltas go out at 5 Hz: well under a
            // second on a loaded CPU. A depth camera that stops, or a mapping node that dies or
            // starves, passes this within two seconds.
            map_stale_s: 2.0,
            offload: OffloadConfig::default(),
        }
    }
}

/// Why a flight did not arrive.
#[derive(Debug, thiserror::Error)]
pub enum NavError {
    /// The planner found no way (its status).
    #[error("no path to the goal: planner said {0:?}")]
    NoPath(PlanStatus),
    /// The goal or the start is no place for the drone, and why, measured in the navigator's map.
    #[error("{0}")]
    Refused(String),
    /// The planner did not answer in time.
    #[error("planner did not answer: {0}")]
    Planner(String),
    /// Zenoh failed.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// No pose to start from.
    #[error("no pose received")]
    NoPose,
    /// The flight took far longer than planned.
    #[error("not at the goal {0:.1} s after the trajectory ended")]
    Late(f64),
    /// The map stopped following the drone (no depth frame integrated for this long, s).
    #[error("the map has not followed the drone for {0:.1} s (no depth frame integrated)")]
    MapStale(f64),
    /// The flight came no nearer its goal.
    #[error(
        "no progress: {left_m:.2} m from the goal after {for_s:.0} s and {replans} replans without coming nearer"
    )]
    NoProgress {
        /// Distance left, m.
        left_m: f64,
        /// Time without progress, s.
        for_s: f64,
        /// Replans in that time.
        replans: u32,
    },
}

/// Whether a flight is getting anywhere: the nearest it has come to its goal, and since when.
struct Progress {
    best_m: f64,
    since_ns: u64,
    replans: u32,
    /// How long it may come no nearer, s: [`NO_PROGRESS_S`], or longer for a plan whose detour
    /// takes longer.
    patience_s: f64,
}

impl Progress {
    fn new(left_m: f64, now_ns: u64) -> Self {
        Self { best_m: left_m, since_ns: now_ns, replans: 0, patience_s: NO_PROGRESS_S }
    }

    /// At `left_m` from the goal at `now_ns`: the failure, once it has come no nearer for
    /// its patience or [`MAX_STALLED_REPLANS`] replans.
    fn check(&mut self, left_m: f64, now_ns: u64) -> Result<(), NavError> {
        if left_m < self.best_m - PROGRESS_M {
            *self = Self { patience_s: self.patience_s, ..Self::new(left_m, now_ns) };
        }
        let for_s = now_ns.saturating_sub(self.since_ns) as f64 / NS_PER_S as f64;
        if for_s > self.patience_s || self.replans > MAX_STALLED_REPLANS {
            return Err(NavError::NoProgress { left_m, for_s, replans: self.replans });
        }
        Ok(())
    }

    /// Time that does not count (a hold, a wait for the map) ended at `now_ns`.
    fn excuse(&mut self, now_ns: u64) {
        self.since_ns = now_ns;
    }
}

/// Flights made, for reports.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct NavReport {
    /// Plans requested (the first included).
    pub plans: u32,
    /// Replans because the map blocked the way.
    pub replans: u32,
    /// Times it held because no replan came.
    pub holds: u32,
    /// Of the plans, those computed on the ground.
    pub plans_ground: u32,
    /// Plans meant for the ground that were computed onboard (no answer in time, no path, or a
    /// path the drone's own map refused).
    pub fallbacks: u32,
    /// The ground's last measured round trip (reply time less its compute time), ms.
    pub ground_rtt_ms: Option<f64>,
    /// Times it hovered because the map had stopped following the drone, and the last such wait, s.
    pub map_waits: u32,
    /// The last such wait, s.
    pub last_map_wait_s: f64,
    /// What it did about unseen space ahead.
    pub seen: SeenReport,
}

/// The navigator of one drone.
pub struct Navigator {
    id: Id,
    bus: Bus,
    clock: Clock,
    config: NavConfig,
    bounds: Bounds,
    setpoints: Publisher<Setpoint>,
    pose: Subscriber<PoseStamped>,
    deltas: Subscriber<msg::MapDelta>,
    mirror: MapMirror,
    last: Option<(Point3<f64>, f64)>,
    /// The last setpoint sent (position, yaw): where a hover holds.
    last_setpoint: Option<(Point3<f64>, f64)>,
    next_id: u64,
    /// While true, the flight holds where it is (the mission's `hold`); it replans from there when
    /// released.
    pause: Option<tokio::sync::watch::Receiver<bool>>,
    /// What it has done so far.
    pub report: NavReport,
    trajectories: Publisher<PlanReply>,
    cpu: CpuWindow,
    /// After the ground failed to answer, it is not asked again before this (wall time, s since
    /// the CPU window's start): a ground that left costs one timeout, not one per plan.
    ground_retry_at_s: f64,
}

/// A ground planner that did not answer is asked again after this long, s.
const GROUND_RETRY_S: f64 = 20.0;

/// CPU load over a sliding window, from `/proc` (real time: load is a wall-clock matter).
struct CpuWindow {
    samples: std::collections::VecDeque<(f64, uav_protocol::proc_stats::CpuCounters)>,
    watch: uav_protocol::clock::Stopwatch,
}

impl CpuWindow {
    fn new() -> Self {
        Self { samples: std::collections::VecDeque::new(), watch: uav_protocol::clock::Stopwatch::start() }
    }

    /// Seconds since the window started (wall time).
    fn now_s(&self) -> f64 {
        self.watch.elapsed().as_secs_f64()
    }

    /// True if the whole computer's CPU averaged `threshold_pct` or more over the last `window_s`
    /// (with at least that much history).
    fn saturated(&mut self, threshold_pct: f64, window_s: f64) -> bool {
        let now = self.watch.elapsed().as_secs_f64();
        self.samples.push_back((now, uav_protocol::proc_stats::read_cpu()));
        // Keep the newest sample at least a window old, and nothing older.
        while self.samples.len() > 2 && self.samples[1].0 <= now - window_s {
            self.samples.pop_front();
        }
        let (Some(&(t0, old)), Some(&(t1, new))) = (self.samples.front(), self.samples.back()) else {
            return false;
        };
        if t1 - t0 < window_s || threshold_pct <= 0.0 {
            // No history yet: a zero threshold counts as saturated (forced offloading).
            return threshold_pct <= 0.0;
        }
        let (_, system_pct) = uav_protocol::proc_stats::cpu_percent(old, new, t1 - t0);
        f64::from(system_pct) >= threshold_pct
    }
}

fn point(p: &Point3<f64>) -> Point {
    Point { x: p.x, y: p.y, z: p.z }
}

/// The setpoint of trajectory sample `s`, stamped `stamp_ns`.
fn setpoint_of(s: &Sample, stamp_ns: u64) -> Setpoint {
    Setpoint {
        header: Header::new(stamp_ns, "world"),
        position: point(&s.position),
        velocity: s.velocity.into(),
        acceleration: s.acceleration.into(),
        yaw_rad: s.yaw_rad,
        yaw_rate_rad_s: s.yaw_rate_rad_s,
    }
}

/// Keeps `q` among the unseen points looked at (`flown`: and flown into), the newest
/// [`LOOKED_KEPT`].
fn remember(looked: &mut Vec<(Point3<f64>, bool)>, q: Point3<f64>, flown: bool) {
    if looked.len() >= LOOKED_KEPT {
        looked.remove(0);
    }
    looked.push((q, flown));
}

fn trajectory_of(reply: &PlanReply, heading: Heading) -> Trajectory {
    let segments = reply
        .trajectory
        .iter()
        .map(|s| Segment {
            axes: [Quintic { c: s.x }, Quintic { c: s.y }, Quintic { c: s.z }],
            yaw: Quintic { c: s.yaw },
            duration_s: s.duration_s,
        })
        .collect();
    Trajectory::from_segments(segments, heading)
}

impl Navigator {
    /// A navigator for drone `id` within `bounds`, following the map with `map_params`.
    pub async fn new(
        id: Id,
        bus: Bus,
        clock: Clock,
        config: NavConfig,
        bounds: Bounds,
        map_params: MapParams,
    ) -> Result<Self, BusError> {
        Ok(Self {
            setpoints: bus.publisher(&keys::setpoint(&id)).await?,
            pose: bus.subscriber(&keys::pose(&id)).await?,
            deltas: bus.subscriber(&keys::map_delta(&id)).await?,
            mirror: MapMirror::new(map_params),
            last: None,
            last_setpoint: None,
            next_id: 1,
            pause: None,
            report: NavReport::default(),
            trajectories: bus.publisher(&keys::trajectory(&id)).await?,
            cpu: CpuWindow::new(),
            ground_retry_at_s: 0.0,
            id,
            bus,
            clock,
            config,
            bounds,
        })
    }

    /// Holds while `pause` is true.
    pub fn set_pause(&mut self, pause: tokio::sync::watch::Receiver<bool>) {
        self.pause = Some(pause);
    }

    /// If paused: holds at `at` until released (true), else false at once.
    async fn held(&mut self, at: &Point3<f64>, yaw: f64) -> Result<bool, NavError> {
        let Some(mut pause) = self.pause.clone() else { return Ok(false) };
        if !*pause.borrow_and_update() {
            return Ok(false);
        }
        self.hold(at, yaw).await?;
        while *pause.borrow_and_update() {
            if pause.changed().await.is_err() {
                break;
            }
        }
        Ok(true)
    }

    /// If paused: holds where it was told to be (the last setpoint, or the pose) until released
    /// (true), else false at once. The flight calls it between behaviours, so a hold that came in
    /// a take-off or a capture takes effect as that ends.
    pub async fn hold_while_paused(&mut self) -> Result<bool, NavError> {
        if !self.pause.as_ref().is_some_and(|p| *p.borrow()) {
            return Ok(false);
        }
        let (at, yaw) = match self.last_setpoint {
            Some(s) => s,
            None => self.pose_now().await?,
        };
        self.held(&at, yaw).await
    }

    /// How old the map is: since the newest depth frame in it (or, with none yet, forever), s.
    fn map_age_s(&self) -> f64 {
        self.mirror
            .stamp_ns()
            .map_or(f64::INFINITY, |s| self.clock.now_ns().saturating_sub(s) as f64 / NS_PER_S as f64)
    }

    /// If the map is stale: hovers at `at` until it follows the drone again (true), or fails after
    /// [`MAP_PATIENCE_S`]; else false at once.
    async fn map_waited(&mut self, at: &Point3<f64>, yaw: f64) -> Result<bool, NavError> {
        if self.map_age_s() <= self.config.map_stale_s {
            return Ok(false);
        }
        let period = secs_to_ns(1.0 / self.config.rate_hz);
        let from = self.clock.now_ns();
        tracing::warn!(
            "navigator: the map is {:.1} s old: hovering until it follows again",
            self.map_age_s()
        );
        self.report.map_waits += 1;
        while self.map_age_s() > self.config.map_stale_s {
            let waited_s = (self.clock.now_ns() - from) as f64 / NS_PER_S as f64;
            self.report.last_map_wait_s = waited_s;
            if waited_s > MAP_PATIENCE_S {
                return Err(NavError::MapStale(self.map_age_s()));
            }
            self.hold(at, yaw).await?;
            self.clock.sleep(period).await;
            self.drain().await;
        }
        Ok(true)
    }

    /// Takes in the pose and map deltas waiting; true if the map changed.
    async fn drain(&mut self) -> bool {
        for p in self.pose.drain() {
            let q = p.msg.pose.orientation.to_unit().map_or(0.0, |q| q.euler_angles().2);
            self.last =
                Some((Point3::new(p.msg.pose.position.x, p.msg.pose.position.y, p.msg.pose.position.z), q));
        }
        let mut changed = false;
        for d in self.deltas.drain() {
            self.mirror.apply(&d.msg, self.clock.now_ns());
            changed |= !d.msg.states.is_empty();
        }
        changed | self.mirror.catch_up(&self.bus, &self.id, self.clock.now_ns()).await
    }

    /// The latest pose (position, yaw), waiting for one (bounded) if none came yet.
    pub async fn pose_now(&mut self) -> Result<(Point3<f64>, f64), NavError> {
        for _ in 0..100 {
            self.drain().await;
            if let Some(p) = self.last {
                return Ok(p);
            }
            self.clock.sleep(NS_PER_S / 20).await;
        }
        Err(NavError::NoPose)
    }

    async fn request_plan(
        &mut self,
        start: &Point3<f64>,
        yaw: f64,
        goal: &Point3<f64>,
        budget_ms: u32,
    ) -> Result<PlanReply, NavError> {
        let request = PlanRequest {
            header: Header::new(self.clock.now_ns(), "world"),
            request_id: self.next_id,
            requester: self.id.to_string(),
            start: point(start),
            start_velocity: msg::Vector3 { x: yaw.cos(), y: yaw.sin(), z: 0.0 },
            goal: point(goal),
            goal_tolerance_m: 0.05,
            map_version: self.mirror.map().version(),
            budget_ms,
            radius_m: self.config.radius_m,
            cruise_speed_m_s: self.config.cruise_m_s,
            seed: self.next_id,
            // The ground's planner learns this drone's area from it.
            bounds_min: point(&Point3::from(self.bounds.min)),
            bounds_max: point(&Point3::from(self.bounds.max)),
            ..PlanRequest::default()
        };
        self.next_id += 1;
        if self.offloading() {
            match self.ask_ground(&request).await {
                Ok(reply) => {
                    self.report.plans += 1;
                    self.report.plans_ground += 1;
                    self.publish_plan(&reply).await;
                    return Ok(reply);
                }
                Err(why) => {
                    self.report.fallbacks += 1;
                    tracing::info!("navigator: planning onboard instead: {why}");
                }
            }
        }
        self.report.plans += 1;
        // Wall-clock patience: the budget plus the round trip, generously.
        let timeout = Duration::from_millis(u64::from(budget_ms) * 3 + 2_000);
        let reply: PlanReply = self
            .bus
            .query(&keys::plan_onboard(&self.id), &request, timeout)
            .await
            .map_err(|e| NavError::Planner(e.to_string()))?;
        match reply.status {
            PlanStatus::Exact => {}
            PlanStatus::InvalidGoal => return Err(NavError::Refused(self.why_no_place("goal", goal))),
            PlanStatus::InvalidStart => return Err(NavError::Refused(self.why_no_place("start", start))),
            other => return Err(NavError::NoPath(other)),
        }
        self.publish_plan(&reply).await;
        Ok(reply)
    }

    /// Why the planner refused `p` as its `what` (goal or start): outside the flight volume, or
    /// how near the map's nearest obstacle is against the room the drone needs.
    fn why_no_place(&self, what: &str, p: &Point3<f64>) -> String {
        let env = Environment::map(self.mirror.map().clone(), self.bounds, UnknownPolicy::Free);
        let at = format!("the {what} ({:.2}, {:.2}, {:.2})", p.x, p.y, p.z);
        if !env.bounds().contains(p) {
            let b = &self.bounds;
            return format!(
                "{at} is outside the flight volume ({:.1}..{:.1}, {:.1}..{:.1}, {:.1}..{:.1})",
                b.min[0], b.max[0], b.min[1], b.max[1], b.min[2], b.max[2]
            );
        }
        let radius_m = self.config.radius_m;
        let clear_m = env.obstacle_distance(p, radius_m + 1.0);
        let voxel_m = env.quantization_m();
        format!(
            "{at} has {clear_m:.2} m to the nearest obstacle in the map (voxels of {voxel_m:.2} m) where the \
             drone needs {radius_m:.2} m, its radius and margin, and no place within {:.1} m has it",
            uav_autonomy::plan::in_map::GOAL_REPAIR_M
        )
    }

    /// The plan flown, for the ground and the recording (`planner_host` says where it was computed).
    async fn publish_plan(&mut self, reply: &PlanReply) {
        if let Err(e) = self.trajectories.put(reply).await {
            tracing::warn!("navigator: trajectory not published: {e}");
        }
    }

    /// True if this plan should go to the ground, by the offload policy.
    fn offloading(&mut self) -> bool {
        let o = self.config.offload;
        let rtt_ok = self.report.ground_rtt_ms.is_none_or(|r| r <= o.max_rtt_ms);
        if self.cpu.now_s() < self.ground_retry_at_s {
            return false;
        }
        match o.policy {
            OffloadPolicy::Never => false,
            OffloadPolicy::Always => true,
            OffloadPolicy::Auto => rtt_ok && self.cpu.saturated(o.cpu_threshold_pct, o.window_s),
        }
    }

    /// The ground planner's answer to `request`, checked against the drone's own map; why not, if
    /// it cannot be used (no ground, late, no path, or a path the map refuses).
    async fn ask_ground(&mut self, request: &PlanRequest) -> Result<PlanReply, String> {
        let o = self.config.offload;
        // The ground's planner spends its whole (larger) budget; a loaded machine adds to it.
        let patience_ms = f64::from(request.budget_ms) * o.ground_budget_factor * 1.5 + o.max_rtt_ms + 300.0;
        let watch = uav_protocol::clock::Stopwatch::start();
        let reply: PlanReply = self
            .bus
            .query(&keys::plan_ground(&self.id), request, uav_protocol::clock::duration_s(patience_ms / 1e3))
            .await
            .map_err(|e| {
                self.ground_retry_at_s = self.cpu.now_s() + GROUND_RETRY_S;
                format!("the ground planner did not answer (not asked again for {GROUND_RETRY_S:.0} s): {e}")
            })?;
        self.report.ground_rtt_ms = Some((watch.elapsed_ms() - reply.compute_time_ms).max(0.0));
        if reply.status != PlanStatus::Exact {
            return Err(format!("the ground planner found no path ({:?})", reply.status));
        }
        if !self.path_is_free(&reply.path) {
            return Err("the ground's path crosses the drone's own map".into());
        }
        Ok(reply)
    }

    /// The place nearest `p` at its height, within `across_m` of it horizontally, where the drone's
    /// planning sphere is in space the map has seen free: `p` itself if it is. A level camera
    /// never looks below the drone, so the space under a look point stays unknown while the floor
    /// a few metres out is seen; assuming the unknown empty there, as paths may, would be a guess.
    /// `Err` says why no place qualifies.
    pub fn seen_free_near(&self, p: &Point3<f64>, across_m: f64) -> Result<Point3<f64>, String> {
        let env = Environment::map(self.mirror.map().clone(), self.bounds, UnknownPolicy::Occupied);
        let validity = Validity::new(&env, DroneShape::Sphere { radius_m: self.config.radius_m }, 0.0, 0.05);
        if validity.is_valid(p) {
            return Ok(*p);
        }
        // Rings outwards, 0.1 m apart, points on each about 0.1 m apart: the first ring with a
        // place in it holds the nearest (to 0.1 m).
        let rings = (across_m / SEEN_STEP_M).floor() as u32;
        for ring in 1..=rings {
            let r = f64::from(ring) * SEEN_STEP_M;
            let n = ((2.0 * std::f64::consts::PI * r / SEEN_STEP_M).ceil() as u32).max(6);
            let found = (0..n)
                .map(|k| f64::from(k) * 2.0 * std::f64::consts::PI / f64::from(n))
                .map(|a| Point3::new(p.x + r * a.cos(), p.y + r * a.sin(), p.z))
                .find(|q| validity.is_valid(q));
            if let Some(q) = found {
                return Ok(q);
            }
        }
        Err(format!(
            "no place within {across_m:.1} m of ({:.2}, {:.2}, {:.2}) at that height is in space the map has \
             seen free for the drone's {:.2} m",
            p.x, p.y, p.z, self.config.radius_m
        ))
    }

    /// True if every segment of `path` is free in the navigator's map.
    fn path_is_free(&self, path: &[Point]) -> bool {
        let env = Environment::map(self.mirror.map().clone(), self.bounds, UnknownPolicy::Free);
        let validity = Validity::new(&env, DroneShape::Sphere { radius_m: self.config.radius_m }, 0.0, 0.05);
        let points: Vec<Point3<f64>> = path.iter().map(|p| Point3::new(p.x, p.y, p.z)).collect();
        // As the planner may, the path can step out of the margin first.
        let free_from = points.iter().position(|p| validity.is_valid(p)).unwrap_or(points.len());
        points.len() >= 2
            && points[free_from.min(points.len() - 1)..]
                .windows(2)
                .all(|w| validity.motion_valid(&w[0], &w[1]))
    }

    /// True if the trajectory from `t` on (up to the lookahead: by default all that remains) is free
    /// in the mirror.
    fn ahead_is_free(&self, trajectory: &Trajectory, t: f64) -> bool {
        self.free_between(trajectory, t, t + self.config.lookahead_s)
    }

    /// True if the trajectory from `t` to `end_s` (or its end) is free in the mirror.
    fn free_between(&self, trajectory: &Trajectory, t: f64, end_s: f64) -> bool {
        let env = Environment::map(self.mirror.map().clone(), self.bounds, UnknownPolicy::Free);
        let validity = Validity::new(&env, DroneShape::Sphere { radius_m: self.config.radius_m }, 0.0, 0.05);
        let end = trajectory.duration_s().min(end_s);
        let mut u = t;
        let mut previous: Option<Point3<f64>> = None;
        let mut start_clearance_m = None;
        while u <= end {
            let Some(s) = trajectory.sample(u) else { return true };
            match previous {
                Some(p) if !validity.motion_valid(&p, &s.position) => return false,
                Some(_) => previous = Some(s.position),
                // A plan may start inside the margin (the planner steps out to the nearest free
                // point first): the check begins where the trajectory is free, and until then it
                // must not go deeper in.
                None => {
                    let c = validity.clearance(&s.position, 1.0);
                    if c < *start_clearance_m.get_or_insert(c) - DEEPER_M {
                        return false;
                    }
                    previous = (c >= 0.0).then_some(s.position);
                }
            }
            u += 0.2;
        }
        true
    }

    async fn send(&mut self, sp: Setpoint) -> Result<(), NavError> {
        self.last_setpoint = Some((Point3::new(sp.position.x, sp.position.y, sp.position.z), sp.yaw_rad));
        self.setpoints.put(&sp).await?;
        Ok(())
    }

    /// Holds where it is (position setpoint, no velocity).
    async fn hold(&mut self, at: &Point3<f64>, yaw: f64) -> Result<(), NavError> {
        let sp = uav_fc::flight::hold_setpoint(at.coords, yaw, self.clock.now_ns());
        self.send(sp).await
    }

    /// Flies to `goal` with the heading along the path; replans when the map blocks the way.
    pub async fn fly_to(&mut self, goal: &Point3<f64>) -> Result<(), NavError> {
        self.fly_to_with(goal, Heading::AlongPath).await
    }

    /// Flies to `goal` with `heading` (along the path, or locked on a marker); replans when the map
    /// blocks the way.
    pub async fn fly_to_with(&mut self, goal: &Point3<f64>, heading: Heading) -> Result<(), NavError> {
        let (mut from, mut yaw) = self.pose_now().await?;
        let period = secs_to_ns(1.0 / self.config.rate_hz);
        let mut budget = self.config.budget_ms;
        let mut late = 0;
        let mut progress = Progress::new((from - goal).norm(), self.clock.now_ns());
        // Unseen points it stopped and looked at in this flight (and whether it flew into them).
        let mut looked: Vec<(Point3<f64>, bool)> = Vec::new();
        loop {
            // No plan on a map that has stopped following the drone.
            self.drain().await;
            if self.map_waited(&from, yaw).await? {
                progress.excuse(self.clock.now_ns());
            }
            // A planner that found no way in its budget gets more tries with more time: twice
            // the budget, then four times the first plan's (a replan's short budget can fall short
            // where the way lies over or round what was just seen).
            let mut attempt = self.request_plan(&from, yaw, goal, budget).await;
            for more in [budget.saturating_mul(2), self.config.budget_ms.saturating_mul(4)] {
                if !matches!(attempt, Err(NavError::NoPath(_))) {
                    break;
                }
                attempt = self.request_plan(&from, yaw, goal, more).await;
            }
            let reply = match attempt {
                Ok(r) => r,
                Err(e) => {
                    self.report.holds += 1;
                    self.hold(&from, yaw).await?;
                    return Err(e);
                }
            };
            let mut trajectory = trajectory_of(&reply, heading);
            if !self.ahead_is_free(&trajectory, 0.0) {
                // The curve through the waypoints bulges past a corner the path keeps clear (a path
                // along a wall at its margin came 0.15 m nearer): stop at each waypoint instead.
                let path: Vec<Point3<f64>> = reply.path.iter().map(|p| Point3::new(p.x, p.y, p.z)).collect();
                trajectory = Trajectory::stopping_at_waypoints(&path, &self.limits(), heading, yaw);
            }
            progress.patience_s = NO_PROGRESS_S.max(1.5 * trajectory.duration_s());
            // Where the plan ends: the goal, or the nearest place with room for the drone beside
            // a goal the map shows a little too near an obstacle (the planner's repair).
            let end = trajectory.sample(trajectory.duration_s()).map_or(*goal, |s| s.position);
            let arrive_m = self.config.arrive_m;
            let arrived = |at: &Point3<f64>| {
                (at - goal).norm() <= arrive_m
                    || ((end - goal).norm() <= GOAL_REPAIR_M && (at - end).norm() <= arrive_m)
            };
            let t0 = self.clock.now_ns();
            let mut blocked = false;
            let mut next = t0;
            loop {
                // Held (the mission's `hold`): once released, replan from where it held.
                if self.held(&from, yaw).await? {
                    progress.excuse(self.clock.now_ns());
                    break;
                }
                let t = (self.clock.now_ns() - t0) as f64 / NS_PER_S as f64;
                if self.drain().await && !self.ahead_is_free(&trajectory, t) {
                    blocked = true;
                    break;
                }
                // Nor flying on one: hover, and once it follows again, replan from there.
                if self.map_waited(&from, yaw).await? {
                    progress.excuse(self.clock.now_ns());
                    break;
                }
                if let Some((at, _)) = self.last
                    && let Err(e) = progress.check((at - goal).norm(), self.clock.now_ns())
                {
                    self.report.holds += 1;
                    self.hold(&from, yaw).await?;
                    return Err(e);
                }
                let Some(s) = trajectory.sample(t) else { break };
                // Never into space the map has not seen within the stopping distance: stop short,
                // look, and replan from there once the map has seen it.
                if let Some(q) = unseen_ahead(
                    self.mirror.map(),
                    &trajectory,
                    t,
                    self.limits().accel_m_s2,
                    self.config.radius_m,
                ) && self.stop_short_of(&q, &trajectory, t, &mut looked).await?
                {
                    (from, yaw) = self.last_setpoint.unwrap_or((from, yaw));
                    break;
                }
                self.send(setpoint_of(&s, self.clock.now_ns())).await?;
                (from, yaw) = (s.position, s.yaw_rad);
                if t >= trajectory.duration_s() {
                    let (at, at_yaw) = self.pose_now().await?;
                    if arrived(&at) {
                        return Ok(());
                    }
                    // Still short of the goal well after the trajectory ended (pushed off it, or the
                    // autopilot lagging): fly on from where the drone really is, a few times.
                    if t > trajectory.duration_s() + LATE_S {
                        late += 1;
                        if late > MAX_LATE_REPLANS {
                            return Err(NavError::Late(t - trajectory.duration_s()));
                        }
                        (from, yaw) = (at, at_yaw);
                        break;
                    }
                }
                next += period;
                self.clock.sleep_until(next).await;
            }
            if blocked {
                // Stop where the setpoint is and replan from there, quickly.
                self.report.replans += 1;
                progress.replans += 1;
                if let Some((at, _)) = self.last
                    && let Err(e) = progress.check((at - goal).norm(), self.clock.now_ns())
                {
                    self.report.holds += 1;
                    self.hold(&from, yaw).await?;
                    return Err(e);
                }
                self.hold(&from, yaw).await?;
                budget = self.config.replan_budget_ms;
            }
        }
    }

    /// The limits its trajectories are timed with.
    fn limits(&self) -> Limits {
        Limits::cruising(self.config.cruise_m_s)
    }

    /// Unseen space at `q` within the stopping distance ahead: the first time, stops where the
    /// setpoint is, turns the camera towards `q` if it lies outside its view, waits for the map
    /// and says to replan (true). A point near one it has already looked at is flown into (false):
    /// the camera cannot see it from here.
    async fn stop_short_of(
        &mut self,
        q: &Point3<f64>,
        trajectory: &Trajectory,
        t: f64,
        looked: &mut Vec<(Point3<f64>, bool)>,
    ) -> Result<bool, NavError> {
        if let Some(near) = looked.iter_mut().find(|(l, _)| (l - q).norm() <= LOOKED_NEAR_M) {
            if !near.1 {
                near.1 = true;
                self.report.seen.blind += 1;
                tracing::info!(
                    "navigator: ({:.2}, {:.2}, {:.2}) stayed unseen after looking: flying on into it",
                    q.x,
                    q.y,
                    q.z
                );
            }
            // Following points of the same blind stretch pass too.
            remember(looked, *q, true);
            return Ok(false);
        }
        self.report.seen.stops += 1;
        self.brake(trajectory, t).await?;
        let (at, yaw) = self.last_setpoint.unwrap_or_else(|| self.last.unwrap_or((*q, 0.0)));
        let to = q - at;
        let bearing = to.y.atan2(to.x);
        if to.x.hypot(to.y) > 0.15 && wrap_pi(bearing - yaw).abs() > LOOK_OFF_HEADING_RAD {
            self.report.seen.looks += 1;
            self.turn_to(bearing).await?;
        }
        self.hover(SEE_WAIT_S).await?;
        remember(looked, *q, false);
        Ok(true)
    }

    /// Stops on `trajectory` from its setpoint at `t`, braking at the acceleration limit along the
    /// trajectory itself (space already checked), and holds where it stopped. A hold at the
    /// setpoint instead would carry the drone its stopping distance past it and back.
    async fn brake(&mut self, trajectory: &Trajectory, t: f64) -> Result<(), NavError> {
        let Some(now) = trajectory.sample(t) else { return Ok(()) };
        let (speed, accel) = (now.velocity.norm(), self.limits().accel_m_s2);
        // The trajectory ahead by arc length, far enough to stop on.
        let stop_m = super::seen_ahead::stopping_distance_m(speed, accel);
        let mut ahead = vec![(0.0, now)];
        let (mut u, mut arc_m) = (t, 0.0);
        while arc_m < stop_m && u < trajectory.duration_s() {
            u += 0.01;
            let Some(s) = trajectory.sample(u) else { break };
            arc_m += ahead.last().map_or(0.0, |(_, p)| (s.position - p.position).norm());
            ahead.push((arc_m, s));
        }
        let period_s = 1.0 / self.config.rate_hz;
        let mut next = self.clock.now_ns();
        let mut tau = 0.0;
        let mut k = 0;
        while speed > 0.0 && tau < speed / accel {
            let along_m = speed * tau - 0.5 * accel * tau * tau;
            while k + 1 < ahead.len() && ahead[k + 1].0 <= along_m {
                k += 1;
            }
            let s = ahead[k].1;
            let tangent = s.velocity.try_normalize(1e-9).unwrap_or_else(nalgebra::Vector3::zeros);
            let sp = Setpoint {
                header: Header::new(self.clock.now_ns(), "world"),
                position: point(&s.position),
                velocity: (tangent * (speed - accel * tau)).into(),
                acceleration: (-tangent * accel).into(),
                yaw_rad: s.yaw_rad,
                yaw_rate_rad_s: 0.0,
            };
            self.send(sp).await?;
            tau += period_s;
            next += secs_to_ns(period_s);
            self.clock.sleep_until(next).await;
        }
        let (at, yaw) = (ahead[k].1.position, ahead[k].1.yaw_rad);
        self.hold(&at, yaw).await
    }

    /// Turns in place to `yaw_rad` at `YAW_RATE_RAD_S`, then holds until the heading is within
    /// `YAW_TOLERANCE_RAD` (bounded by `TURN_PATIENCE_S` beyond the turn's own time).
    pub async fn turn_to(&mut self, yaw_rad: f64) -> Result<(), NavError> {
        let (pose_at, start) = self.pose_now().await?;
        // It turns where it was sent (the flight's goal), not where the pose is as it arrives: held
        // at the pose, the drone settled past its goal, once 0.15 m nearer a wall than planned.
        let at = match self.last_setpoint {
            Some((p, _)) if (p - pose_at).norm() <= self.config.arrive_m => p,
            _ => pose_at,
        };
        let delta = wrap_pi(yaw_rad - start);
        let turn_s = delta.abs() / YAW_RATE_RAD_S;
        let period = secs_to_ns(1.0 / self.config.rate_hz);
        let mut t0 = self.clock.now_ns();
        let mut next = t0;
        loop {
            let t = (self.clock.now_ns() - t0) as f64 / NS_PER_S as f64;
            let yaw = start + delta * (t / turn_s.max(1e-6)).min(1.0);
            // A hold freezes the turn where it is; it goes on from there when released.
            let paused_at = self.clock.now_ns();
            if self.held(&at, yaw).await? {
                let paused = self.clock.now_ns() - paused_at;
                t0 += paused;
                next += paused;
                continue;
            }
            self.hold(&at, yaw).await?;
            self.drain().await;
            let now_yaw = self.last.map_or(start, |l| l.1);
            if t >= turn_s && wrap_pi(now_yaw - yaw_rad).abs() <= YAW_TOLERANCE_RAD {
                return Ok(());
            }
            if t > turn_s + TURN_PATIENCE_S {
                return Err(NavError::Late(t - turn_s));
            }
            next += period;
            self.clock.sleep_until(next).await;
        }
    }

    /// Turns a full circle in place (three thirds, each the short way round), ending where it began.
    pub async fn look_around(&mut self) -> Result<(), NavError> {
        let (_, start) = self.pose_now().await?;
        for k in 1..=3 {
            self.turn_to(start + f64::from(k) * std::f64::consts::TAU / 3.0).await?;
        }
        Ok(())
    }

    /// Holds where it is for `seconds` (setpoints keep streaming, as offboard needs).
    pub async fn hover(&mut self, seconds: f64) -> Result<(), NavError> {
        let (at, yaw) = self.pose_now().await?;
        let (at, yaw) = self.last_setpoint.unwrap_or((at, yaw));
        let period = secs_to_ns(1.0 / self.config.rate_hz);
        let mut end = self.clock.now_ns() + secs_to_ns(seconds);
        while self.clock.now_ns() < end {
            // A hold does not count towards the hover (a capture's settling starts again after it).
            let paused_at = self.clock.now_ns();
            if self.held(&at, yaw).await? {
                end += self.clock.now_ns() - paused_at;
                continue;
            }
            self.hold(&at, yaw).await?;
            self.drain().await;
            self.clock.sleep(period).await;
        }
        Ok(())
    }

    /// The latest pose (position, yaw), if one came.
    pub fn pose(&self) -> Option<(Point3<f64>, f64)> {
        self.last
    }

    /// The map as the navigator follows it.
    pub fn map(&self) -> &uav_autonomy::map::OccupancyMap {
        self.mirror.map()
    }

    /// A velocity-free hold at the last setpoint (or the pose).
    pub async fn stop(&mut self) -> Result<(), NavError> {
        let (at, yaw) = match self.last {
            Some(p) => p,
            None => self.pose_now().await?,
        };
        self.hold(&at, yaw).await
    }
}
