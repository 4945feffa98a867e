//! The mission's flight: the executive decides what runs, the behaviours fly it. Targets from the
//! detection node allocate `inspect(DMG[id])` as they come; while the drone flies to an exploration
//! point, a new target can preempt the flight (the executive's attentional regulation says when).

use std::collections::{BTreeMap, BTreeSet};
use std::sync::{Arc, Mutex};

use nalgebra::{Isometry3, Point3};
use tokio::sync::watch;
use uav_autonomy::executive::{
    Assignment, Behaviour, Context, Corners, Decision, Executive, Item, NodeState, Outcome,
};
use uav_autonomy::inspection::viewpoints::{self, Placement, TargetViewpoints, ViewpointParams};
use uav_autonomy::map::OccupancyMap;
use uav_autonomy::plan::env::{DroneShape, Environment, UnknownPolicy, Validity};
use uav_autonomy::plan::trajectory::Heading;
use uav_protocol::BusError;
use uav_protocol::bus::Subscriber;
use uav_protocol::keys;
use uav_protocol::msg::{
    self, FcCommandKind, FcState, InspectionTarget, MissionPhase, PoseStamped, TaskState,
};

use super::capture::{Camera, PASSING_POLL_NS, POLL_NS, patience_ns};
use super::{Ctx, Progress, fc, lock};
use crate::nodes::fc::SAFETY_ACTION;
use crate::nodes::navigator::{NavConfig, NavError, Navigator, Passed};

/// Viewpoints keep this clear of the map's occupied voxels beyond the planning radius (itself the
/// drone's radius plus a margin), m.
const VIEWPOINT_MARGIN_M: f64 = 0.05;
/// The parameter inspection targets bind to in mission files.
const TARGET_PARAM: &str = "DMG";
/// A look around at another height moves at most this far across to where the camera has seen
/// the drone's space free, m: a level camera at 1.5 m sees the floor from about 2 m out.
const LOOK_ACROSS_M: f64 = 2.5;

/// A marker the detection node made a target of.
#[derive(Debug, Clone)]
struct Target {
    world_from_marker: Isometry3<f64>,
    side_m: f64,
    /// Why the side the pose assumes is disputed (then the spot is not inspected).
    side_dispute: Option<String>,
}

/// What the flight knows besides the navigator (kept apart so a flight in progress can borrow the
/// navigator while new targets come in).
struct Mind {
    ctx: Ctx,
    exec: Executive,
    targets_in: Subscriber<InspectionTarget>,
    fc_state: Subscriber<FcState>,
    pose: Subscriber<PoseStamped>,
    targets: BTreeMap<u32, Target>,
    /// Markers whose approach lies in another drone's area (their owner inspects them).
    foreign: BTreeSet<u32>,
    position: Point3<f64>,
    /// Where it took off: the one floor place known free (it rose through that column), where it
    /// lands again.
    home: Option<Point3<f64>>,
    battery: f64,
    started_ns: u64,
    progress: Arc<Mutex<Progress>>,
}

/// How a behaviour ended.
enum Ended {
    Outcome(Outcome),
    /// A more emphasised activity took over.
    Preempted(Assignment),
}

impl From<Result<(), NavError>> for Ended {
    fn from(r: Result<(), NavError>) -> Self {
        Self::Outcome(r.map_or_else(|e| Outcome::Failed(e.to_string()), |()| Outcome::Done))
    }
}

impl Mind {
    /// Takes in pose, battery and new targets, and decides.
    fn step(&mut self) -> Decision {
        self.take_in();
        let now_s = uav_protocol::clock::ns_to_secs(self.ctx.clock.now_ns().saturating_sub(self.started_ns));
        let decision = self.exec.step(&Context { position: self.position, battery: self.battery, now_s });
        self.publish();
        decision
    }

    fn take_in(&mut self) {
        for p in self.pose.drain() {
            let q = p.msg.pose.position;
            self.position = Point3::new(q.x, q.y, q.z);
        }
        for s in self.fc_state.drain() {
            if s.msg.battery_remaining.is_finite() {
                self.battery = f64::from(s.msg.battery_remaining);
            }
        }
        let targets: Vec<_> = self.targets_in.drain().collect();
        for t in targets {
            self.add_target(&t.msg);
        }
    }

    /// A target from the detection node: `inspect(DMG[id])` is allocated the first time; later
    /// sightings refine its pose (a spot is inspected once).
    fn add_target(&mut self, t: &InspectionTarget) {
        let Some(world_from_marker) = t.world_from_marker.to_isometry() else { return };
        let id = t.marker_id;
        // The anchor of its emphasis and of its owner: the ideal approach viewpoint.
        let (approach, _) = viewpoints::ideal(
            &world_from_marker,
            self.ctx.mission.viewpoints.standoff_m,
            self.ctx.mission.viewpoints.square_side_m,
        );
        if !self.ctx.area.claims(&approach.position) && !self.targets.contains_key(&id) {
            if self.foreign.insert(id) {
                tracing::info!(
                    "mission: marker {id} is another drone's: its approach lies outside this area"
                );
            }
            return;
        }
        // A publisher that leaves the side out (0) assumes the configured one.
        let side_m = if t.marker_side_m > 0.0 { t.marker_side_m } else { self.ctx.detection.side_of(id) };
        let side_dispute = (!t.side_dispute.is_empty()).then(|| t.side_dispute.clone());
        self.targets.insert(id, Target { world_from_marker, side_m, side_dispute });
        let priority = self.ctx.mission.priority.get(&id).copied().unwrap_or(0.0);
        let item = Item { param: TARGET_PARAM.into(), index: id, anchor: approach.position, priority };
        if self.exec.add_item(item).is_some() {
            tracing::info!("mission: marker {id} is a target: inspect(DMG[{id}]) allocated");
        }
    }

    /// The executive's state and the spot counts, for `mission/status` and `uav/<id>/executive`.
    fn publish(&self) {
        let nodes: Vec<msg::TaskNode> = self
            .exec
            .nodes()
            .iter()
            .map(|n| msg::TaskNode {
                id: n.id as u32,
                parent: n.parent.map_or(-1, |p| p as i32),
                name: n.name.clone(),
                concrete: n.behaviour.is_some(),
                state: match n.state {
                    NodeState::Waiting => TaskState::Waiting,
                    NodeState::Enabled => TaskState::Enabled,
                    NodeState::Running => TaskState::Running,
                    NodeState::Postponed => TaskState::Postponed,
                    NodeState::Accomplished => TaskState::Accomplished,
                    NodeState::Failed => TaskState::Failed,
                },
                emphasis: n.emphasis,
                behaviour: n.behaviour.map_or("", Behaviour::name).to_string(),
                reason: n.reason.clone(),
            })
            .collect();
        let spots = self.exec.instances(TARGET_PARAM);
        let mut p = lock(&self.progress);
        p.found = spots.len() as u32;
        p.inspected = spots.iter().filter(|(n, _)| n.state == NodeState::Accomplished).count() as u32;
        p.skipped = spots.iter().filter(|(n, _)| n.state == NodeState::Failed).count() as u32;
        p.reached =
            self.exec.instances("WP").iter().filter(|(n, _)| n.state == NodeState::Accomplished).count()
                as u32;
        p.active = self.exec.running().map_or(-1, |r| r as i32);
        p.nodes = nodes;
    }

    /// The first of `vps` with space `map` has not seen within the navigator's radius beside it
    /// (the drone and its margin: a ray grazing a box's face clears the voxels along it, and in
    /// the arena the face's own voxels, never hit, sat 0.35 m from a corner), and how far.
    async fn unseen_beside(&self, vps: &TargetViewpoints, map: &OccupancyMap) -> Option<(&'static str, f64)> {
        let (map, bounds, vps, radius_m) =
            (map.clone(), self.ctx.world.bounds, vps.clone(), self.ctx.nav.radius_m);
        self.ctx
            .clock
            .compute(move || {
                viewpoints::unseen_beside(&vps, radius_m, &Environment::map(map, bounds, UnknownPolicy::Free))
            })
            .await
            .ok()
            .flatten()
    }

    /// The viewpoints of marker `id` in the map as it is now.
    async fn place(&self, id: u32, map: &OccupancyMap) -> Result<(Target, TargetViewpoints), String> {
        let target = self.targets.get(&id).cloned().ok_or_else(|| format!("marker {id} is not a target"))?;
        if let Some(why) = &target.side_dispute {
            return Err(format!("marker size disputed: {why}"));
        }
        let params = ViewpointParams { marker_side_m: target.side_m, ..self.ctx.mission.viewpoints };
        let (map, bounds) = (map.clone(), self.ctx.world.bounds);
        let shape = DroneShape::Sphere { radius_m: self.ctx.nav.radius_m };
        let pose = target.world_from_marker;
        // Tens of sight lines through the map: off the async runtime.
        let placed = self
            .ctx
            .clock
            .compute(move || {
                let env = Environment::map(map, bounds, UnknownPolicy::Free);
                viewpoints::place(&pose, &params, &Validity::new(&env, shape, VIEWPOINT_MARGIN_M, 0.1))
            })
            .await
            .map_err(|e| format!("viewpoint placement failed: {e}"))?;
        if placed.placement == Placement::Infeasible {
            return Err(format!("no feasible viewpoints: {}", placed.reason));
        }
        if placed.placement == Placement::Adjusted {
            tracing::info!("marker {id}: viewpoints adjusted: {}", placed.reason);
        }
        Ok((target, placed))
    }
}

/// Hovers until the camera has a settled image, and publishes the capture (a missing image is
/// reported in the mission's last error, not a failure of the inspection).
async fn capture(
    nav: &mut Navigator,
    camera: &mut Camera,
    mind: &Mind,
    id: u32,
    target: &Target,
    viewpoint: &str,
) -> Result<(), NavError> {
    nav.hover(mind.ctx.mission.settle_s).await?;
    let since_ns = mind.ctx.clock.now_ns();
    // Hovering between looks: offboard control needs the setpoints to go on.
    while !shot(camera, mind, id, target, viewpoint, since_ns).await? {
        nav.hover(POLL_NS as f64 * 1e-9).await?;
    }
    Ok(())
}

/// Publishes the capture from the newest image stamped at or after `since_ns` (true); or says
/// there is none yet (false), or none within the camera's patience (true, noted in the mission's
/// last error: a missing image is not a failed inspection).
async fn shot(
    camera: &mut Camera,
    mind: &Mind,
    id: u32,
    target: &Target,
    viewpoint: &str,
    since_ns: u64,
) -> Result<bool, NavError> {
    if let Some(c) = camera.take(since_ns, id, viewpoint, &target.world_from_marker, target.side_m) {
        if !c.marker_in_view {
            tracing::warn!("marker {id}: not fully in view at {viewpoint}");
        }
        camera.publish(&c).await?;
        return Ok(true);
    }
    if mind.ctx.clock.now_ns() > since_ns + patience_ns() {
        lock(&mind.progress).last_error = format!("marker {id}: no image at {viewpoint}");
        return Ok(true);
    }
    Ok(false)
}

/// Nearer than this to the take-off place, the drone lands where it is, m.
const HOME_TOLERANCE_M: f64 = 0.3;

/// Flights the approach may take. A target first fused from far off can be its mirror image
/// (the pose ambiguity of a small marker): the views on the way and at the viewpoint refine it,
/// and the drone flies again to where the refined estimate puts the viewpoint.
const APPROACH_PASSES: usize = 3;
/// A marker estimate that moved less than this during a pass is settled, m.
const MARKER_SETTLED_M: f64 = 0.05;
/// Or turned less than this, degrees (3 degrees swing a 2 m standoff's viewpoint by 0.1 m).
const MARKER_SETTLED_DEG: f64 = 3.0;

/// The approach viewpoint with the heading aligned on the marker (the first trajectory), flown
/// again while the closer views move the marker's estimate, then the capture there.
async fn approach(nav: &mut Navigator, camera: &mut Camera, mind: &mut Mind, id: u32) -> Result<(), String> {
    let (mut target, vps) = mind.place(id, nav.map()).await?;
    let mut a = vps.approach;
    for pass in 1..=APPROACH_PASSES {
        nav.fly_to(&a.position).await.map_err(|e| format!("approach: {e}"))?;
        nav.turn_to(a.yaw_rad).await.map_err(|e| format!("facing the marker: {e}"))?;
        nav.hover(mind.ctx.mission.settle_s).await.map_err(|e| format!("approach: {e}"))?;
        mind.take_in();
        let Some(refined) = mind.targets.get(&id) else { break };
        let (was, now) = (&target.world_from_marker, &refined.world_from_marker);
        let moved_m = (now.translation.vector - was.translation.vector).norm();
        let turned_deg = now.rotation.angle_to(&was.rotation).to_degrees();
        if moved_m <= MARKER_SETTLED_M && turned_deg <= MARKER_SETTLED_DEG {
            break;
        }
        if pass == APPROACH_PASSES {
            tracing::warn!(
                "marker {id}: its estimate still moves ({moved_m:.2} m, {turned_deg:.0} degrees); capturing here"
            );
            break;
        }
        tracing::info!(
            "marker {id}: the closer views moved its estimate by {moved_m:.2} m and {turned_deg:.0} degrees; placing the approach again"
        );
        let (refined, vps) = mind.place(id, nav.map()).await?;
        target = refined;
        a = vps.approach;
    }
    capture(nav, camera, mind, id, &target, a.name).await.map_err(|e| e.to_string())
}

/// The square TL, TR, BR, BL with the heading locked on the marker (the second trajectory), a
/// capture at each corner: one trajectory through them, captured in passing (`Corners::Pass`;
/// what a cut flight left is flown corner by corner), or a leg to each, stopping there.
async fn square(nav: &mut Navigator, camera: &mut Camera, mind: &Mind, id: u32) -> Result<(), String> {
    let (mut target, mut vps) = mind.place(id, nav.map()).await?;
    // The camera has looked at the marker, not beside the drone: where the map has not seen the
    // space beside a viewpoint, the drone looks around first (in the arena, an unseen face of the
    // box behind the square let a corner be placed 0.02 m from touching it).
    if let Some((name, d)) = mind.unseen_beside(&vps, nav.map()).await {
        tracing::info!("marker {id}: unseen space {d:.2} m beside {name}: looking around before the square");
        nav.look_around().await.map_err(|e| format!("looking around: {e}"))?;
        (target, vps) = mind.place(id, nav.map()).await?;
    }
    let heading = Heading::LockedOn(Point3::from(target.world_from_marker.translation.vector));
    let mut passed = 0;
    if mind.ctx.mission.corners == Corners::Pass {
        let corners: Vec<Point3<f64>> = vps.square.iter().map(|v| v.position).collect();
        // Room for every corner: the flight never waits on the captures.
        let (tx, mut rx) = tokio::sync::mpsc::channel::<Passed>(corners.len().max(1));
        let flying = &mut *nav;
        let fly = async move {
            // `tx` goes when the flight ends, and with it the captures' wait.
            let flown = flying.fly_through(&corners, heading, &tx).await;
            drop(tx);
            flown
        };
        let shoot = async {
            // Each from the first image after the corner was passed, while the flight goes on.
            while let Some((k, at_ns)) = rx.recv().await {
                while !shot(camera, mind, id, &target, vps.square[k].name, at_ns).await? {
                    mind.ctx.clock.sleep(PASSING_POLL_NS).await;
                }
            }
            Ok::<(), NavError>(())
        };
        let (flown, shot) = tokio::join!(fly, shoot);
        passed = flown.map_err(|e| format!("square: {e}"))?;
        shot.map_err(|e| e.to_string())?;
        if passed < vps.square.len() {
            tracing::info!(
                "marker {id}: the square was cut after {passed} corners: the rest corner by corner"
            );
        }
    }
    for v in &vps.square[passed..] {
        nav.fly_to_with(&v.position, heading).await.map_err(|e| format!("{}: {e}", v.name))?;
        capture(nav, camera, mind, id, &target, v.name).await.map_err(|e| e.to_string())?;
    }
    Ok(())
}

fn outcome(r: Result<(), String>) -> Ended {
    Ended::Outcome(r.map_or_else(Outcome::Failed, |()| Outcome::Done))
}

/// Runs `behaviour` while taking in new targets; `Err` with what the executive starts instead if
/// it preempts the behaviour (the flight then stops where it is).
async fn preemptible(
    behaviour: impl Future<Output = Result<(), NavError>>,
    mind: &mut Mind,
) -> Result<Ended, Assignment> {
    tokio::pin!(behaviour);
    loop {
        tokio::select! {
            biased;
            r = &mut behaviour => return Ok(r.into()),
            t = mind.targets_in.recv_valid() => {
                // Closed: no more targets; the behaviour runs to its end.
                let Ok(t) = t else { return Ok((&mut behaviour).await.into()) };
                mind.add_target(&t.msg);
                if let Decision::Start(b) = mind.step() {
                    return Err(b);
                }
            }
        }
    }
}

/// Runs one behaviour. A flight to an exploration point gives way when the executive, told of a
/// new target, starts something else.
async fn run(nav: &mut Navigator, camera: &mut Camera, mind: &mut Mind, a: &Assignment) -> Ended {
    let ctx = mind.ctx.clone();
    let target_id = a.item.as_ref().map(|i| i.index);
    match a.behaviour {
        Behaviour::Takeoff => {
            mind.home = nav.pose_now().await.ok().map(|(p, _)| p);
            outcome(
                fc(&ctx.bus, &ctx.id, FcCommandKind::Takeoff, ctx.mission.height_m)
                    .await
                    .map_err(|e| format!("takeoff: {e}")),
            )
        }
        Behaviour::Land => {
            // Straight down from where the mission ended may be onto a box the camera never saw
            // from above: back over the take-off place first, at the height it is at.
            if let (Some(home), Ok((here, _))) = (mind.home, nav.pose_now().await)
                && (home.xy() - here.xy()).norm() > HOME_TOLERANCE_M
                && let Err(e) = nav.fly_to(&Point3::new(home.x, home.y, here.z)).await
            {
                tracing::warn!("mission: could not fly back over the take-off place ({e}); landing here");
            }
            outcome(
                fc(&ctx.bus, &ctx.id, FcCommandKind::Land, 0.0).await.map_err(|e| format!("landing: {e}")),
            )
        }
        Behaviour::Hover => nav.hover(2.0).await.into(),
        Behaviour::FlyTo => {
            let Some(goal) = a.item.as_ref().map(|i| i.anchor) else {
                return outcome(Err("fly_to needs a point".into()));
            };
            preemptible(nav.fly_to(&goal), mind).await.unwrap_or_else(Ended::Preempted)
        }
        Behaviour::LookAround => {
            let Some(point) = a.item.as_ref().map(|i| i.anchor) else {
                return outcome(Err("look_around needs a point".into()));
            };
            let heights = ctx.mission.look_heights_m.clone();
            let look = async {
                for dz in heights {
                    if dz != 0.0 {
                        // A height with no room for the drone is skipped, not the whole look; one
                        // never seen (the level camera does not look below the drone) moves out
                        // to where the camera has seen it free.
                        let there =
                            match nav.seen_free_near(&(point + nalgebra::Vector3::z() * dz), LOOK_ACROSS_M) {
                                Ok(there) => there,
                                Err(why) => {
                                    tracing::info!("mission: no look around {dz:+.1} m here: {why}");
                                    continue;
                                }
                            };
                        // The look at the point itself is done: a height the planner finds no
                        // way to is skipped, not the point (arena 8 lost one so, seed 2).
                        match nav.fly_to(&there).await {
                            Err(e @ (NavError::Refused(_) | NavError::NoPath(_))) => {
                                tracing::info!("mission: no look around {dz:+.1} m here: {e}");
                                continue;
                            }
                            other => other?,
                        }
                    }
                    nav.look_around().await?;
                }
                Ok(())
            };
            preemptible(look, mind).await.unwrap_or_else(Ended::Preempted)
        }
        Behaviour::Approach | Behaviour::InspectSquare => {
            let Some(id) = target_id else { return outcome(Err("inspection needs a target".into())) };
            if a.behaviour == Behaviour::Approach {
                lock(&mind.progress).phase = MissionPhase::Inspecting;
                outcome(approach(nav, camera, mind, id).await)
            } else {
                outcome(square(nav, camera, mind, id).await)
            }
        }
    }
}

/// Resolves with the fc node's words when it takes a safety action on its own (its state's text
/// says so until a new command).
async fn taken_over(fc_state: &Subscriber<FcState>) -> String {
    loop {
        match fc_state.recv_valid().await {
            Ok(s) if s.msg.status_text.contains(SAFETY_ACTION) => return s.msg.status_text,
            Ok(_) => {}
            // Without the fc node's state there is nothing to watch; the flight goes on.
            Err(_) => std::future::pending::<()>().await,
        }
    }
}

/// The whole mission: the executive's decisions, each behaviour run to its end (or preempted),
/// until the root task is accomplished; a low battery ends it with a landing.
pub(super) async fn fly(ctx: Ctx, progress: Arc<Mutex<Progress>>, pause: watch::Receiver<bool>) {
    let end = |phase: MissionPhase| lock(&progress).end(phase, ctx.clock.now_ns());
    let fail = |e: String| {
        let mut p = lock(&progress);
        p.last_error = e;
        p.end(MissionPhase::Failed, ctx.clock.now_ns());
    };
    let setup = async {
        let nav_config = NavConfig { cruise_m_s: ctx.mission.cruise_m_s, ..ctx.nav.clone() };
        let mut nav = Navigator::new(
            ctx.id.clone(),
            ctx.bus.clone(),
            ctx.clock.clone(),
            nav_config,
            ctx.world.bounds,
            ctx.map.clone(),
        )
        .await?;
        nav.set_pause(pause);
        let camera = Camera::new(&ctx.bus, &ctx.id, ctx.body_from_rgb).await?;
        let points: Vec<Point3<f64>> =
            ctx.world.exploration_points.iter().map(|p| Point3::from(*p)).collect();
        let mind = Mind {
            exec: Executive::new(ctx.mission.library.clone(), &points),
            targets_in: ctx.bus.subscriber(&keys::targets(&ctx.id)).await?,
            fc_state: ctx.bus.subscriber(&keys::fc_state(&ctx.id)).await?,
            pose: ctx.bus.subscriber(&keys::pose(&ctx.id)).await?,
            targets: BTreeMap::new(),
            foreign: BTreeSet::new(),
            position: Point3::origin(),
            home: None,
            battery: 1.0,
            started_ns: ctx.clock.now_ns(),
            progress: progress.clone(),
            ctx: ctx.clone(),
        };
        Ok::<_, BusError>((nav, camera, mind))
    };
    let safety = match ctx.bus.subscriber(&keys::fc_state(&ctx.id)).await {
        Ok(s) => s,
        Err(e) => return fail(e.to_string()),
    };
    let (mut nav, mut camera, mut mind) = match setup.await {
        Ok(s) => s,
        Err(e) => return fail(e.to_string()),
    };
    let mut next: Option<Assignment> = None;
    let mut idle_s = 0.0;
    let mut map_waits = 0;
    loop {
        let a = match next.take() {
            Some(a) => a,
            None => match mind.step() {
                Decision::Done => break,
                Decision::Start(a) => a,
                Decision::Continue | Decision::Idle(_) if idle_s > ctx.mission.idle_limit_s => {
                    return fail(format!("nothing could run for {idle_s:.0} s"));
                }
                Decision::Continue | Decision::Idle(_) => {
                    idle_s += 0.5;
                    if let Err(e) = nav.hover(0.5).await {
                        return fail(e.to_string());
                    }
                    continue;
                }
            },
        };
        idle_s = 0.0;
        if mind.battery < ctx.mission.land_battery && a.behaviour != Behaviour::Land {
            lock(&progress).last_error =
                format!("battery at {:.0}%: the mission ends with a landing", mind.battery * 100.0);
            lock(&progress).phase = MissionPhase::Landing;
            return match fc(&ctx.bus, &ctx.id, FcCommandKind::Land, 0.0).await {
                Ok(()) => end(MissionPhase::Landed),
                Err(e) => fail(format!("landing: {e}")),
            };
        }
        {
            let mut p = lock(&progress);
            p.phase = match a.behaviour {
                Behaviour::Takeoff => MissionPhase::TakingOff,
                Behaviour::Land => MissionPhase::Landing,
                Behaviour::Approach | Behaviour::InspectSquare => MissionPhase::Inspecting,
                Behaviour::FlyTo | Behaviour::LookAround | Behaviour::Hover => MissionPhase::Exploring,
            };
        }
        // A hold that came as the last behaviour ended (a take-off, a capture) holds here.
        if let Err(e) = nav.hold_while_paused().await {
            return fail(e.to_string());
        }
        tracing::info!("mission: {} ({})", mind.exec.nodes()[a.node].name, a.behaviour.name());
        let ended = tokio::select! {
            biased;
            ended = run(&mut nav, &mut camera, &mut mind, &a) => ended,
            why = taken_over(&safety) => {
                // The fc node's safety action (a stale pose: hold or land) owns the vehicle now.
                mind.publish();
                let mut p = lock(&progress);
                p.last_error = format!("the flight controller took over: {why}");
                p.end(MissionPhase::Aborted, ctx.clock.now_ns());
                return;
            }
        };
        match ended {
            Ended::Outcome(o) => {
                if let Outcome::Failed(reason) = &o {
                    tracing::warn!("mission: {} failed: {reason}", mind.exec.nodes()[a.node].name);
                    lock(&progress).last_error = format!("{}: {reason}", mind.exec.nodes()[a.node].name);
                }
                // Nothing can go on without the takeoff.
                if a.behaviour == Behaviour::Takeoff && o != Outcome::Done {
                    return fail(lock(&progress).last_error.clone());
                }
                mind.exec.finish(a.node, o);
            }
            Ended::Preempted(b) => {
                // Stop where it is before the next behaviour plans from there.
                if let Err(e) = nav.stop().await {
                    tracing::warn!("mission: stop after preemption: {e}");
                }
                tracing::info!(
                    "mission: {} postponed for {}",
                    mind.exec.nodes()[a.node].name,
                    mind.exec.nodes()[b.node].name
                );
                next = Some(b);
            }
        }
        {
            let mut p = lock(&progress);
            p.plans = nav.report.plans - nav.report.plans_ground;
            p.plans_ground = nav.report.plans_ground;
            p.fallbacks = nav.report.fallbacks;
            p.ground_rtt_ms = nav.report.ground_rtt_ms;
            p.unseen = nav.report.seen;
            if nav.report.map_waits > map_waits {
                map_waits = nav.report.map_waits;
                p.last_error = format!(
                    "the map stopped following the drone: hovered {:.1} s until it did again",
                    nav.report.last_map_wait_s
                );
            }
        }
    }
    mind.publish();
    let seen = nav.report.seen;
    tracing::info!(
        "mission: unseen space ahead: stopped short {} times (turned to look {}), flew on into it unseen {}",
        seen.stops,
        seen.looks,
        seen.blind
    );
    end(MissionPhase::Completed);
}
