//! The mission node: `start` on `uav/<id>/cmd` runs a mission (a task file for the executive, or the
//! built-in explore-and-inspect one): take-off, the exploration points, the inspection of every target
//! the detection node raises (approach, then the square with the camera locked on the marker, a
//! capture at each viewpoint), landing. `stop` and `land` end it and land; `hold` stops the flight
//! where it is and `resume` goes on (replanning from there); `abort` holds, ends the mission and
//! lands. `mission/status` and the executive's state (`uav/<id>/executive`) go out at 2 Hz.

mod capture;
mod flight;

use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use nalgebra::{Isometry3, Point3};
use tokio::sync::watch;
use uav_autonomy::fleet::Area;
use uav_autonomy::map::MapParams;
use uav_autonomy::world::World;
use uav_protocol::clock::{NS_PER_S, secs_to_ns};
use uav_protocol::keys::{self, Id};
use uav_protocol::msg::{
    self, CommandKind, ExecutiveState, FcCommand, FcCommandAck, FcCommandKind, Header, MissionCommandAck,
    MissionPhase, MissionStatus,
};
use uav_protocol::{Bus, BusError, Clock};

use super::navigator::NavConfig;
use crate::config_detection::DetectionConfig;
use crate::config_mission::{GroundLost, MissionConfig};
use uav_autonomy::executive::{DEFAULT_MISSION, Mission, StatedSides};

/// Progress of the running mission, shared by the flight and the command server.
#[derive(Debug, Clone, Default)]
struct Progress {
    phase: MissionPhase,
    reached: u32,
    found: u32,
    inspected: u32,
    skipped: u32,
    distance_m: f64,
    started_ns: u64,
    last_error: String,
    /// Plans computed onboard and on the ground.
    plans: u32,
    plans_ground: u32,
    fallbacks: u32,
    ground_rtt_ms: Option<f64>,
    /// What the navigator did about unseen space ahead.
    unseen: crate::nodes::seen_ahead::SeenReport,
    /// The executive's working memory and its running node (-1 if none).
    nodes: Vec<msg::TaskNode>,
    active: i32,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

async fn fc(bus: &Bus, id: &Id, command: FcCommandKind, altitude_m: f64) -> Result<(), String> {
    let cmd = FcCommand { header: Header::default(), command, altitude_m };
    let ack: FcCommandAck =
        bus.query(&keys::fc_cmd(id), &cmd, Duration::from_mins(2)).await.map_err(|e| e.to_string())?;
    if ack.accepted { Ok(()) } else { Err(ack.reason) }
}

/// Ends the running flight, if any, and lands; the phase is `done` once down.
async fn end_and_land(
    flight: &mut Option<tokio::task::JoinHandle<()>>,
    progress: &Mutex<Progress>,
    bus: &Bus,
    id: &Id,
    done: MissionPhase,
) -> Result<(), String> {
    if let Some(f) = flight.take() {
        f.abort();
    }
    lock(progress).phase = MissionPhase::Landing;
    fc(bus, id, FcCommandKind::Land, 0.0).await?;
    lock(progress).phase = done;
    Ok(())
}

/// The ground stations alive, from their liveliness tokens.
#[derive(Debug, Default)]
struct GroundLink {
    alive: std::collections::BTreeSet<Id>,
    /// When the last one went (none if one is alive, or none was ever seen).
    lost_since_ns: Option<u64>,
    /// The lost-link action was taken for this loss.
    handled: bool,
    /// The mission holds because of it.
    held: bool,
}

impl GroundLink {
    /// Takes in a liveliness change; if this brought a ground back after a loss, how long it was
    /// lost, s.
    fn update(&mut self, event: uav_protocol::bus::Liveliness, now_ns: u64) -> Option<f64> {
        match event {
            uav_protocol::bus::Liveliness::Alive(g) => {
                self.alive.insert(g);
                self.handled = false;
                self.lost_since_ns.take().map(|t| now_ns.saturating_sub(t) as f64 / NS_PER_S as f64)
            }
            uav_protocol::bus::Liveliness::Gone(g) => {
                self.alive.remove(&g);
                if self.alive.is_empty() && self.lost_since_ns.is_none() {
                    self.lost_since_ns = Some(now_ns);
                }
                None
            }
        }
    }

    fn ok(&self) -> bool {
        !self.alive.is_empty()
    }

    /// How long every ground has been gone, s.
    fn lost_for_s(&self, now_ns: u64) -> Option<f64> {
        self.lost_since_ns.map(|t| now_ns.saturating_sub(t) as f64 / NS_PER_S as f64)
    }
}

/// What a flight needs of the node.
#[derive(Clone)]
struct Ctx {
    id: Id,
    bus: Bus,
    clock: Clock,
    world: World,
    area: Area,
    map: MapParams,
    nav: NavConfig,
    mission: Arc<Mission>,
    detection: DetectionConfig,
    body_from_rgb: Isometry3<f64>,
}

/// What the mission node is given.
#[derive(Debug, Clone)]
pub struct MissionSetup {
    /// The mission area: bounds and exploration points.
    pub world: World,
    /// This drone's area: it inspects the markers whose approach lies in it.
    pub area: Area,
    /// The map the navigator follows.
    pub map: MapParams,
    /// How it flies.
    pub nav: NavConfig,
    /// Marker sizes (for the capture's marker box).
    pub detection: DetectionConfig,
    /// The colour camera's mount.
    pub body_from_rgb: Isometry3<f64>,
    /// `[mission]`: what a lost ground link does.
    pub config: MissionConfig,
}

/// Runs the mission node for drone `id` in `world` until `shutdown`.
pub async fn run(
    id: Id,
    setup: MissionSetup,
    bus: Bus,
    clock: Clock,
    mut shutdown: watch::Receiver<bool>,
) -> Result<(), BusError> {
    let MissionSetup { world, area, map, nav, detection, body_from_rgb, config } = setup;
    let grounds = bus.liveliness_events(&keys::Key::all(&keys::GROUND_ALIVE)).await?;
    let mut link = GroundLink::default();
    let commands = bus.queryable(&keys::cmd(&id)).await?;
    let mut status = bus.publisher(&keys::mission_status(&id)).await?;
    let mut executive = bus.publisher(&keys::executive(&id)).await?;
    let poses = bus.subscriber(&keys::pose(&id)).await?;
    // Distance flown: the pose at each status tick, steps under 5 cm being noise.
    let mut anchor: Option<Point3<f64>> = None;
    let mut mission_name = String::new();
    // The marker sides the last mission started states: perception reads them from the status.
    let mut stated = StatedSides::default();
    let progress = Arc::new(Mutex::new(Progress::default()));
    let mut flight: Option<tokio::task::JoinHandle<()>> = None;
    let (pause, pause_rx) = watch::channel(false);
    let period = secs_to_ns(0.5);
    let mut next = clock.now_ns();
    let total = world.exploration_points.len() as u32;
    loop {
        tokio::select! {
            biased;
            _ = shutdown.changed() => if *shutdown.borrow() { break },
            event = grounds.recv() => {
                let Ok(event) = event else { break };
                if let Some(lost_s) = link.update(event, clock.now_ns()) && link.held {
                    // The ground is back: a hold for its sake ends.
                    link.held = false;
                    let mut p = lock(&progress);
                    if p.phase == MissionPhase::Holding {
                        p.phase = MissionPhase::Exploring;
                        p.last_error = format!("ground link lost for {lost_s:.1} s: held until a ground station came back");
                        pause.send_replace(false);
                        tracing::info!("mission: a ground station is back after {lost_s:.1} s; going on");
                    }
                }
            }
            request = commands.recv() => {
                let Ok((cmd, request)) = request else { break };
                let phase = lock(&progress).phase;
                let busy = flight.as_ref().is_some_and(|f| !f.is_finished());
                let (accepted, reason) = match cmd.command {
                    CommandKind::Start if busy => (false, format!("a mission is already running ({phase:?})")),
                    CommandKind::Start => match Mission::parse(if cmd.mission.is_empty() { DEFAULT_MISSION } else { &cmd.mission }, "mission") {
                        Err(e) => (false, format!("bad mission: {e}")),
                        Ok(mission) => {
                            *lock(&progress) = Progress { started_ns: clock.now_ns(), ..Progress::default() };
                            pause.send_replace(false);
                            anchor = None;
                            mission_name = format!("{} in {}", mission.library.name, world.name);
                            stated = mission.marker_sides.clone();
                            // The status (and with it the stated sides) goes out now.
                            next = clock.now_ns();
                            let ctx = Ctx { id: id.clone(), bus: bus.clone(), clock: clock.clone(), world: world.clone(), area, map: map.clone(), nav: nav.clone(), mission: Arc::new(mission), detection: detection.clone(), body_from_rgb };
                            flight = Some(tokio::spawn(flight::fly(ctx, progress.clone(), pause_rx.clone())));
                            (true, format!("running {mission_name}"))
                        }
                    },
                    CommandKind::Stop | CommandKind::Land => match end_and_land(&mut flight, &progress, &bus, &id, MissionPhase::Landed).await {
                        Ok(()) => (true, "landed".into()),
                        Err(e) => (false, format!("landing refused: {e}")),
                    },
                    CommandKind::Hold if busy && matches!(phase, MissionPhase::Exploring | MissionPhase::Inspecting) => {
                        pause.send_replace(true);
                        lock(&progress).phase = MissionPhase::Holding;
                        (true, "holding".into())
                    }
                    CommandKind::Hold if phase == MissionPhase::Holding => (true, "already holding".into()),
                    CommandKind::Hold => (false, format!("nothing to hold: the mission is {phase:?}")),
                    CommandKind::Resume if phase == MissionPhase::Holding => {
                        lock(&progress).phase = MissionPhase::Exploring;
                        pause.send_replace(false);
                        (true, "exploring again".into())
                    }
                    CommandKind::Resume => (false, format!("nothing to resume: the mission is {phase:?}")),
                    CommandKind::Abort if busy => {
                        pause.send_replace(true);
                        match end_and_land(&mut flight, &progress, &bus, &id, MissionPhase::Aborted).await {
                            Ok(()) => (true, "aborted: held, then landed".into()),
                            Err(e) => (false, format!("abort: landing refused: {e}")),
                        }
                    }
                    CommandKind::Abort => (false, format!("nothing to abort: the mission is {phase:?}")),
                };
                let ack = MissionCommandAck { header: Header::new(clock.now_ns(), ""), sequence: cmd.sequence, command: cmd.command, accepted, reason, phase: lock(&progress).phase };
                if let Err(e) = request.reply(&ack).await {
                    tracing::warn!("mission: ack failed: {e}");
                }
            }
            () = clock.sleep_until(next) => {
                next = clock.now_ns() + period;
                let busy = flight.as_ref().is_some_and(|f| !f.is_finished());
                if busy && link.lost_for_s(clock.now_ns()).is_some_and(|s| s >= config.ground_lost_after_s) && !link.handled {
                    link.handled = true;
                    let phase = lock(&progress).phase;
                    match config.ground_lost {
                        GroundLost::Continue => tracing::warn!("mission: every ground station has gone; going on"),
                        GroundLost::Hold if matches!(phase, MissionPhase::Exploring | MissionPhase::Inspecting) => {
                            pause.send_replace(true);
                            link.held = true;
                            let mut p = lock(&progress);
                            p.phase = MissionPhase::Holding;
                            p.last_error = "ground link lost: holding until a ground station is back".into();
                        }
                        GroundLost::Hold => {}
                        GroundLost::Land => {
                            let why = match end_and_land(&mut flight, &progress, &bus, &id, MissionPhase::Aborted).await {
                                Ok(()) => "ground link lost: landed".to_string(),
                                Err(e) => format!("ground link lost; landing refused: {e}"),
                            };
                            tracing::warn!("mission: {why}");
                            lock(&progress).last_error = why;
                        }
                    }
                }
                let mut p = lock(&progress).clone();
                let mut newest = None;
                while let Ok(Some(pose)) = poses.try_recv() {
                    newest = Some(pose.msg.pose.position);
                }
                if let Some(q) = newest {
                    let here = Point3::new(q.x, q.y, q.z);
                    let step = anchor.map_or(0.0, |a| (here - a).norm());
                    if anchor.is_none() || step > 0.05 {
                        let busy = flight.as_ref().is_some_and(|f| !f.is_finished());
                        if busy && anchor.is_some() {
                            lock(&progress).distance_m += step;
                            p.distance_m += step;
                        }
                        anchor = Some(here);
                    }
                }
                let elapsed_s = if p.started_ns == 0 { 0.0 } else { (clock.now_ns() - p.started_ns) as f64 / NS_PER_S as f64 };
                let msg = MissionStatus {
                    header: Header::new(clock.now_ns(), ""),
                    phase: p.phase,
                    mission_name: mission_name.clone(),
                    exploration_points_reached: p.reached,
                    exploration_points_total: total,
                    spots_found: p.found,
                    spots_inspected: p.inspected,
                    spots_skipped: p.skipped,
                    distance_m: p.distance_m,
                    elapsed_s,
                    last_error: p.last_error,
                    plans_onboard: p.plans,
                    plans_ground: p.plans_ground,
                    plan_fallbacks: p.fallbacks,
                    ground_rtt_ms: p.ground_rtt_ms.unwrap_or(f64::NAN),
                    unseen_stops: p.unseen.stops,
                    unseen_looks: p.unseen.looks,
                    unseen_blind: p.unseen.blind,
                    stated_marker_side_m: stated.all_m.unwrap_or(0.0),
                    stated_marker_ids: stated.by_id_m.keys().copied().collect(),
                    stated_marker_sides_m: stated.by_id_m.values().copied().collect(),
                    ground_link_ok: link.ok(),
                };
                status.put(&msg).await?;
                let state = ExecutiveState { header: Header::new(clock.now_ns(), ""), nodes: p.nodes, active_node: p.active };
                executive.put(&state).await?;
            }
        }
    }
    if let Some(f) = flight {
        f.abort();
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use uav_protocol::bus::Liveliness;

    #[test]
    fn the_ground_link_is_lost_when_the_last_station_goes_and_back_when_one_returns() {
        let (a, b) = (Id::new("a").unwrap(), Id::new("b").unwrap());
        let mut link = GroundLink::default();
        assert!(!link.ok() && link.lost_for_s(5 * NS_PER_S).is_none(), "never seen is not lost");
        assert_eq!(link.update(Liveliness::Alive(a.clone()), NS_PER_S), None);
        link.update(Liveliness::Alive(b.clone()), NS_PER_S);
        link.update(Liveliness::Gone(a.clone()), 2 * NS_PER_S);
        assert!(link.ok() && link.lost_for_s(3 * NS_PER_S).is_none(), "one station is enough");
        link.update(Liveliness::Gone(b), 4 * NS_PER_S);
        assert!(!link.ok());
        assert_eq!(link.lost_for_s(7 * NS_PER_S), Some(3.0));
        link.handled = true;
        assert_eq!(link.update(Liveliness::Alive(a), 8 * NS_PER_S), Some(4.0), "back after 4 s lost");
        assert!(link.ok() && !link.handled && link.lost_for_s(9 * NS_PER_S).is_none());
    }
}
