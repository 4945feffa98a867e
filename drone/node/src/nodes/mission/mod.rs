//! The mission node: `start` on `uav/<id>/cmd` runs a mission (a task file for the executive, or the
//! built-in explore-and-inspect one): take-off, the exploration points, the inspection of every target
//! the detection node raises (approach, then the square with the camera locked on the marker, a
//! capture at each viewpoint), landing. `stop` and `land` end it and land; `hold` stops the flight
//! where it is in any flying phase and `resume` goes on (replanning from there); `abort` holds, ends
//! the mission and lands. `mission/status` and the executive's state (`uav/<id>/executive`) go out
//! at 2 Hz. What the node decides itself is [`control::Control`]'s; the flight runs as its own task.

mod capture;
mod control;
mod flight;

use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use nalgebra::{Isometry3, Point3};
use tokio::sync::watch;
use uav_autonomy::executive::{DEFAULT_MISSION, Mission, StatedSides};
use uav_autonomy::fleet::Area;
use uav_autonomy::map::MapParams;
use uav_autonomy::world::World;
use uav_protocol::bus::Publisher;
use uav_protocol::clock::{NS_PER_S, ns_to_secs};
use uav_protocol::keys::{self, Id};
use uav_protocol::msg::{
    self, ExecutiveState, FcCommand, FcCommandAck, FcCommandKind, Header, MissionCommand, MissionCommandAck,
    MissionPhase, MissionStatus, Time,
};
use uav_protocol::{Bus, BusError, Clock, NodeContext};

use super::navigator::NavConfig;
use crate::config_detection::DetectionConfig;
use crate::config_mission::MissionConfig;
use control::{Control, GroundAction, Verdict};

/// What the running flight reports, read by the node for the status. The flight is the only writer
/// of `phase` and the counters; the node resets it at a start and notes the ground link's events in
/// `last_error`.
#[derive(Debug, Clone, Default)]
struct Progress {
    phase: MissionPhase,
    reached: u32,
    found: u32,
    inspected: u32,
    skipped: u32,
    started_ns: u64,
    /// When the mission ended (landed, completed, failed, aborted): mission time stops there.
    ended_ns: Option<u64>,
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

impl Progress {
    /// The mission ended at `now_ns` in `phase`; the first end is the one mission time stops at.
    fn end(&mut self, phase: MissionPhase, now_ns: u64) {
        self.phase = phase;
        self.ended_ns.get_or_insert(now_ns);
    }

    /// Mission time at `now_ns`: from the start to now, or to the end once ended, s.
    fn mission_s(&self, now_ns: u64) -> f64 {
        if self.started_ns == 0 {
            return 0.0;
        }
        ns_to_secs(self.ended_ns.unwrap_or(now_ns).saturating_sub(self.started_ns))
    }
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
pub async fn run(ctx: NodeContext, setup: MissionSetup) -> Result<(), BusError> {
    let NodeContext { id, bus, clock, mut shutdown } = ctx;
    let grounds = bus.liveliness_events(&keys::Key::all(&keys::GROUND_ALIVE)).await?;
    let commands = bus.queryable(&keys::cmd(&id)).await?;
    let poses = bus.subscriber(&keys::pose(&id)).await?;
    let mut node = Shell {
        status: bus.publisher(&keys::mission_status(&id)).await?,
        executive: bus.publisher(&keys::executive(&id)).await?,
        pause: watch::channel(false).0,
        control: Control::default(),
        progress: Arc::new(Mutex::new(Progress::default())),
        flight: None,
        distance: Distance::default(),
        mission_name: String::new(),
        stated: StatedSides::default(),
        next_status_ns: clock.now_ns(),
        setup,
        id,
        bus,
        clock,
    };
    loop {
        tokio::select! {
            biased;
            _ = shutdown.changed() => if *shutdown.borrow() { break },
            event = grounds.recv() => {
                let Ok(event) = event else { break };
                node.on_ground(event);
            }
            request = commands.recv() => match request {
                Ok((cmd, request)) => {
                    let ack = node.on_command(cmd).await;
                    if let Err(e) = request.reply(&ack).await {
                        tracing::warn!("mission: ack failed: {e}");
                    }
                }
                Err(BusError::Closed(_)) => break,
                // Refused to the caller already, with the reason; the mission goes on.
                Err(e) => tracing::warn!("mission: a request that is no command: {e}"),
            },
            () = node.clock.sleep_until(node.next_status_ns) => {
                for pose in poses.drain() {
                    node.distance.at(pose.msg.pose.position, node.busy());
                }
                node.on_tick().await?;
            }
        }
    }
    if let Some(f) = node.flight {
        f.abort();
    }
    Ok(())
}

/// Status and executive state go out at this period, ns.
const STATUS_PERIOD_NS: u64 = NS_PER_S / 2;

/// Distance flown: the pose at each status tick, steps under this being noise, m.
const DISTANCE_STEP_M: f64 = 0.05;

/// The distance flown in the running mission.
#[derive(Debug, Default)]
struct Distance {
    anchor: Option<Point3<f64>>,
    flown_m: f64,
}

impl Distance {
    /// The drone is at `q`; it counts while a flight runs (`busy`).
    fn at(&mut self, q: msg::Point, busy: bool) {
        let here = Point3::new(q.x, q.y, q.z);
        let step = self.anchor.map_or(0.0, |a| (here - a).norm());
        if self.anchor.is_none() || step > DISTANCE_STEP_M {
            if busy && self.anchor.is_some() {
                self.flown_m += step;
            }
            self.anchor = Some(here);
        }
    }
}

/// The node's loop state and I/O: the decisions are [`Control`]'s, the flight its own task's.
struct Shell {
    id: Id,
    setup: MissionSetup,
    bus: Bus,
    clock: Clock,
    status: Publisher<MissionStatus>,
    executive: Publisher<ExecutiveState>,
    /// The flight holds while this is true; it follows `control.paused()`.
    pause: watch::Sender<bool>,
    control: Control,
    /// What the flight reports (its phase has no other writer).
    progress: Arc<Mutex<Progress>>,
    flight: Option<tokio::task::JoinHandle<()>>,
    distance: Distance,
    mission_name: String,
    /// The marker sides the last mission started states: perception reads them from the status.
    stated: StatedSides,
    next_status_ns: u64,
}

impl Shell {
    fn busy(&self) -> bool {
        self.flight.as_ref().is_some_and(|f| !f.is_finished())
    }

    fn flight_phase(&self) -> MissionPhase {
        lock(&self.progress).phase
    }

    /// The flight's pause follows the control's.
    fn sync_pause(&self) {
        let paused = self.control.paused();
        self.pause.send_if_modified(|p| std::mem::replace(p, paused) != paused);
    }

    fn on_ground(&mut self, event: uav_protocol::bus::Liveliness) {
        if let Some(note) = self.control.ground_event(event, self.clock.now_ns()) {
            lock(&self.progress).last_error = note;
            self.sync_pause();
        }
    }

    async fn on_command(&mut self, cmd: MissionCommand) -> MissionCommandAck {
        let verdict = self.control.command(cmd.command, self.busy(), self.flight_phase());
        self.sync_pause();
        let (accepted, reason) = match verdict {
            Verdict::Refuse(why) => (false, why),
            Verdict::Accept(what) => (true, what),
            Verdict::Start => self.start(&cmd.mission),
            Verdict::EndAndLand { done } => match self.end_and_land(done).await {
                Ok(()) if done == MissionPhase::Aborted => (true, "aborted: held, then landed".into()),
                Ok(()) => (true, "landed".into()),
                Err(e) => (false, format!("landing refused: {e}")),
            },
        };
        let phase = self.control.phase(self.flight_phase());
        let header = Header::new(self.clock.now_ns(), "");
        MissionCommandAck { header, sequence: cmd.sequence, command: cmd.command, accepted, reason, phase }
    }

    /// Starts the mission in `text` (the built-in one if empty).
    fn start(&mut self, text: &str) -> (bool, String) {
        let text = if text.is_empty() { DEFAULT_MISSION } else { text };
        let mission = match Mission::parse(text, "mission") {
            Ok(m) => m,
            Err(e) => return (false, format!("bad mission: {e}")),
        };
        *lock(&self.progress) = Progress { started_ns: self.clock.now_ns(), ..Progress::default() };
        self.control.started();
        self.sync_pause();
        self.distance = Distance::default();
        let s = &self.setup;
        self.mission_name = format!("{} in {}", mission.library.name, s.world.name);
        self.stated = mission.marker_sides.clone();
        // The status (and with it the stated sides) goes out now.
        self.next_status_ns = self.clock.now_ns();
        let ctx = Ctx {
            id: self.id.clone(),
            bus: self.bus.clone(),
            clock: self.clock.clone(),
            world: s.world.clone(),
            area: s.area,
            map: s.map.clone(),
            nav: s.nav.clone(),
            mission: Arc::new(mission),
            detection: s.detection.clone(),
            body_from_rgb: s.body_from_rgb,
        };
        let flight = flight::fly(ctx, self.progress.clone(), self.pause.subscribe());
        self.flight = Some(tokio::spawn(flight));
        (true, format!("running {}", self.mission_name))
    }

    /// Ends the running flight, if any, and lands; the phase is `done` once down.
    async fn end_and_land(&mut self, done: MissionPhase) -> Result<(), String> {
        if let Some(f) = self.flight.take() {
            f.abort();
        }
        self.control.landing();
        self.sync_pause();
        fc(&self.bus, &self.id, FcCommandKind::Land, 0.0).await?;
        self.control.landed(done);
        let now = self.clock.now_ns();
        lock(&self.progress).ended_ns.get_or_insert(now);
        Ok(())
    }

    async fn on_tick(&mut self) -> Result<(), BusError> {
        let now = self.clock.now_ns();
        self.next_status_ns = now + STATUS_PERIOD_NS;
        let (config, busy, flight) = (self.setup.config, self.busy(), self.flight_phase());
        match self.control.ground_check(&config, now, busy, flight) {
            Some(GroundAction::Continue) => {
                tracing::warn!("mission: every ground station has gone; going on");
            }
            Some(GroundAction::Held) => {
                self.sync_pause();
                lock(&self.progress).last_error =
                    "ground link lost: holding until a ground station is back".into();
            }
            Some(GroundAction::Land) => {
                let why = match self.end_and_land(MissionPhase::Aborted).await {
                    Ok(()) => "ground link lost: landed".to_string(),
                    Err(e) => format!("ground link lost; landing refused: {e}"),
                };
                tracing::warn!("mission: {why}");
                lock(&self.progress).last_error = why;
            }
            None => {}
        }
        let p = lock(&self.progress).clone();
        self.status.put(&self.status_of(&p)).await?;
        let header = Header::new(self.clock.now_ns(), "");
        self.executive.put(&ExecutiveState { header, nodes: p.nodes, active_node: p.active }).await
    }

    fn status_of(&self, p: &Progress) -> MissionStatus {
        let now = self.clock.now_ns();
        MissionStatus {
            header: Header::new(now, ""),
            phase: self.control.phase(p.phase),
            mission_name: self.mission_name.clone(),
            exploration_points_reached: p.reached,
            exploration_points_total: self.setup.world.exploration_points.len() as u32,
            spots_found: p.found,
            spots_inspected: p.inspected,
            spots_skipped: p.skipped,
            distance_m: self.distance.flown_m,
            elapsed_s: p.mission_s(now),
            started: Time::from_ns(p.started_ns),
            last_error: p.last_error.clone(),
            plans_onboard: p.plans,
            plans_ground: p.plans_ground,
            plan_fallbacks: p.fallbacks,
            ground_rtt_ms: p.ground_rtt_ms.unwrap_or(f64::NAN),
            unseen_stops: p.unseen.stops,
            unseen_looks: p.unseen.looks,
            unseen_blind: p.unseen.blind,
            stated_marker_side_m: self.stated.all_m.unwrap_or(0.0),
            stated_marker_ids: self.stated.by_id_m.keys().copied().collect(),
            stated_marker_sides_m: self.stated.by_id_m.values().copied().collect(),
            ground_link_ok: self.control.link.ok(),
        }
    }
}
