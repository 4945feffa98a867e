//! The whole mission in one process, deterministically: the simulator, the drone's nodes and the
//! ground's observer on one thread, on an in-memory bus ([`uav_protocol::Bus::in_memory`]) and an
//! in-memory MAVLink link (`memory://`), with the async runtime's clock paused.
//!
//! The runtime's clock moves only when every task waits, and the simulation steps by that clock
//! ([`uav_sim::Pacer::runtime`]): each step waits until the drone has handled everything the last
//! one produced. The drone's clock is marked lockstep, so its heavy work (mapping, detection,
//! planning, viewpoint placement) runs at once in a fixed order instead of on threads, and its
//! planning budgets count iterations instead of wall time. The same nodes as in deployment run
//! unchanged otherwise. With the same seed two runs give the same `mission.json`, byte for byte,
//! and nothing sleeps: the run takes as long as its computing.

use std::time::Duration;

use anyhow::Context;
use nalgebra::Vector3;
use tokio::sync::watch;
use uav_autonomy::executive::Mission;
use uav_autonomy::fleet::Area;
use uav_autonomy::world::World;
use uav_drone::config::RawDroneConfig;
use uav_drone::config_mission::MissionConfig;
use uav_ground::result::MissionResult;
use uav_planning::offload::OffloadPolicy;
use uav_protocol::bus::LivelinessToken;
use uav_protocol::bus::Subscriber;
use uav_protocol::clock::{Clock, Stopwatch, ns_to_secs, secs_to_ns};
use uav_protocol::config::load_validated;
use uav_protocol::msg::{MissionPhase, MissionStatus};
use uav_protocol::{Bus, Id, keys};
use uav_sim::config::RawSimConfig;

/// What to fly.
#[derive(Debug, Clone)]
pub struct LockstepMission {
    /// The world.
    pub world: World,
    /// The mission file's text.
    pub mission: String,
    /// The simulator's seed.
    pub seed: u64,
    /// Fault schedule for the simulator.
    pub faults: Option<Vec<uav_sim::faults::Fault>>,
    /// Give up after this much simulated time, s.
    pub limit_s: f64,
    /// The drone's `[mission]`: what it does when the ground station goes.
    pub drone_mission: MissionConfig,
    /// The ground station leaves mid-mission (and perhaps comes back).
    pub ground_away: Option<GroundAway>,
    /// Printed marker sides the operator states, per id, m (`[detection] marker_sizes` of
    /// `drone.toml`); the rest are the configured default.
    pub marker_sizes: std::collections::BTreeMap<u32, f64>,
    /// Write the flight to this CSV file ([`crate::trace`]).
    pub trace: Option<std::path::PathBuf>,
    /// An operator holds and resumes once in each of these ([`crate::operator`]).
    pub hold_in: Vec<String>,
    /// A hostile peer sends malformed input from this simulated second on ([`crate::hostile`]).
    pub hostile_from_s: Option<f64>,
}

/// When the ground station is away: its liveliness token is undeclared at `from_s` and a new
/// station's declared at `back_s` (never, if `None`), s of simulated time. The host keeps
/// observing throughout, as a recorder would.
#[derive(Debug, Clone, Copy)]
pub struct GroundAway {
    /// Leaves at, s.
    pub from_s: f64,
    /// Back at, s.
    pub back_s: Option<f64>,
}

impl LockstepMission {
    /// `mission` (the mission file's text) on `world` with `seed`, no faults, the drone's
    /// default `[mission]` and the ground present throughout.
    pub fn new(world: World, mission: String, seed: u64, limit_s: f64) -> Self {
        Self {
            world,
            mission,
            seed,
            faults: None,
            limit_s,
            drone_mission: MissionConfig::default(),
            ground_away: None,
            marker_sizes: std::collections::BTreeMap::new(),
            trace: None,
            hold_in: Vec::new(),
            hostile_from_s: None,
        }
    }
}

/// What a run came to.
#[derive(Debug, Clone)]
pub struct LockstepRun {
    /// `mission.json`.
    pub result: MissionResult,
    /// Simulated time at the end, s.
    pub sim_s: f64,
    /// Wall time the run took, s.
    pub wall_s: f64,
    /// With the ground away: how long the mission said `Holding` in that time, s, and the
    /// farthest the vehicle (its true position) moved from where the hold began, m.
    pub away_hold: Option<(f64, f64)>,
    /// Every distinct `last_error` the mission's status said, in order (mission.json keeps the
    /// last only).
    pub notes: Vec<String>,
    /// Flight into space the map had not seen ([`crate::blind`]).
    pub blind: crate::blind::BlindReport,
    /// The true heading against the true direction of travel in transit ([`crate::heading`]).
    pub heading: crate::heading::HeadingReport,
    /// The operator's holds ([`LockstepMission::hold_in`]).
    pub holds: Vec<crate::operator::HeldIn>,
    /// What the hostile peer sent ([`LockstepMission::hostile_from_s`]).
    pub hostile: crate::hostile::Sent,
}

/// Counts runs in this process, so each registers its own MAVLink link name.
static RUNS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// Flies `m` in lockstep (see the module docs).
pub fn fly(m: &LockstepMission) -> anyhow::Result<LockstepRun> {
    let wall = Stopwatch::start();
    // The runtime's own random choices (a watch channel's waiters, an unbiased select!) from a
    // fixed seed: with them, the order tasks run in is the same every run.
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .start_paused(true)
        .rng_seed(tokio::runtime::RngSeed::from_bytes(&m.seed.to_le_bytes()))
        .build()?;
    let run = runtime.block_on(run(m.clone()))?;
    Ok(LockstepRun { wall_s: wall.elapsed().as_secs_f64(), ..run })
}

/// The run (all but its wall time).
async fn run(m: LockstepMission) -> anyhow::Result<LockstepRun> {
    let mission = Mission::parse(&m.mission, "the lockstep mission")?;
    let bus = Bus::in_memory();
    let id = Id::new("1")?;
    // The simulator as the demo runs it: colour frames at 5 Hz for the detection.
    let mut sim_config = load_validated::<RawSimConfig>(None)?;
    sim_config.seed = m.seed;
    sim_config.vehicles = 1;
    if let Some(c) = sim_config.cameras.as_mut() {
        c.rgb.rate_hz = 5.0;
    }
    let mut sim = uav_sim::Simulation::in_memory(m.world.clone(), &sim_config)?;
    if let Some(f) = m.faults.clone() {
        sim.set_faults(f);
    }
    let link = format!("lockstep-{}", RUNS.fetch_add(1, std::sync::atomic::Ordering::Relaxed));
    sim.attach(0, &link)?;
    // The drone stops first (landing, if it is still flying, needs the simulator) and the
    // simulator after it.
    let (stop_sim, sim_stopped) = watch::channel(false);
    let (stop_drone, drone_stopped) = watch::channel(false);
    let sim_task = {
        let bus = bus.clone();
        tokio::spawn(async move {
            uav_sim::run_paced(sim, &sim_config, &bus, sim_stopped, uav_sim::Pacer::runtime()).await
        })
    };
    // The drone: its built-in configuration on the in-memory link, planning onboard only (the
    // offload policy reads the machine's CPU load, which no run repeats).
    let mut config = load_validated::<RawDroneConfig>(None)?;
    config.fc.url = format!("memory://{link}");
    config.offload.policy = OffloadPolicy::Never;
    config.mission = m.drone_mission;
    config.detection.marker_sizes.extend(m.marker_sizes.iter().map(|(&id, &side)| (id, side)));
    let clock = bus.sim_clock().await?.lockstep();
    let drone_task = {
        let (bus, clock, id, world) = (bus.clone(), clock.clone(), id.clone(), m.world.clone());
        tokio::spawn(async move {
            use uav_drone::config::NodeKind;
            let nodes = [
                NodeKind::Fc,
                NodeKind::Health,
                NodeKind::Mapping,
                NodeKind::Planner,
                NodeKind::Detection,
                NodeKind::Mission,
            ];
            let workspace = uav_drone::Workspace::whole(world);
            uav_drone::run(id, &config, &nodes, Some(workspace), bus, clock, drone_stopped).await
        })
    };
    // The ground: present (its liveliness token), waiting for the drone's PX4 link, then flying.
    let ground = bus.liveliness_token(&keys::ground_alive(&Id::new("ground")?)).await?;
    let (held_tx, held) = watch::channel(None);
    let presence =
        tokio::spawn(ground_presence(bus.clone(), clock.clone(), id.clone(), ground, m.ground_away, held_tx));
    let (holds_tx, holds) = watch::channel(Vec::new());
    let operator = (!m.hold_in.is_empty()).then(|| {
        let run = crate::operator::hold_in_each(
            bus.clone(),
            clock.clone(),
            id.clone(),
            m.hold_in.clone(),
            holds_tx,
        );
        tokio::spawn(run)
    });
    let (hostile_tx, hostile) = watch::channel(crate::hostile::Sent::default());
    let pestering = m.hostile_from_s.map(|from_s| {
        tokio::spawn(crate::hostile::pester(bus.clone(), clock.clone(), id.clone(), from_s, hostile_tx))
    });
    let (notes_tx, notes) = watch::channel(Vec::new());
    let noting = tokio::spawn(notes_of(bus.subscriber(&keys::mission_status(&id)).await?, notes_tx));
    let tracing = match m.trace.clone() {
        Some(path) => Some(crate::trace::start(&bus, &id, path).await?),
        None => None,
    };
    let accel_m_s2 = uav_autonomy::plan::trajectory::Limits::default().accel_m_s2;
    // The navigator's sphere (drone.toml does not change it).
    let radius_m = uav_drone::nodes::navigator::NavConfig::default().radius_m;
    let (watching, blind) = crate::blind::start(&bus, &id, accel_m_s2, radius_m).await?;
    let (facing, heading) = crate::heading::start(&bus, &id).await?;
    let fc_state = bus.subscriber(&keys::fc_state(&id)).await?;
    tokio::time::timeout(Duration::from_mins(1), async {
        while !fc_state.recv_valid().await.is_ok_and(|s| s.msg.connected) {}
    })
    .await
    .context("the drone's PX4 link did not come up within 60 simulated seconds")?;
    let limit = uav_protocol::clock::duration_s(m.limit_s);
    let flown = tokio::time::timeout(limit, uav_ground::demo::fly(&bus, &clock, &id, &m.mission, None)).await;
    let end_ns = clock.now_ns();
    if let Some(p) = pestering {
        p.abort();
        if let Ok(Err(e)) = p.await {
            return Err(e.context("the hostile peer"));
        }
    }
    let _ = stop_drone.send(true);
    let drone = tokio::time::timeout(Duration::from_mins(2), drone_task).await;
    let _ = stop_sim.send(true);
    let sim = sim_task.await;
    presence.abort();
    if let Ok(Err(e)) = presence.await {
        return Err(e.context("the ground's presence"));
    }
    let away_hold = *held.borrow();
    if let Some(operator) = operator {
        operator.abort();
        if let Ok(Err(e)) = operator.await {
            return Err(e.context("the operator"));
        }
    }
    let holds = holds.borrow().clone();
    noting.abort();
    if let Some(t) = tracing {
        t.abort();
    }
    let notes = notes.borrow().clone();
    watching.abort();
    facing.abort();
    let (blind, heading) = (blind.borrow().clone(), *heading.borrow());
    let (_, seen) =
        flown.map_err(|_| anyhow::anyhow!("the mission did not end within {} simulated s", m.limit_s))??;
    drone.context("the drone did not stop within 120 simulated s")?.context("the drone task")??;
    sim.context("the simulator task")??;
    let area = Area::whole(&m.world.bounds);
    Ok(LockstepRun {
        result: MissionResult::build(&m.world, &area, id.as_str(), &mission, m.seed, &seen),
        sim_s: ns_to_secs(end_ns),
        wall_s: 0.0,
        away_hold,
        notes,
        blind,
        heading,
        holds,
        hostile: *hostile.borrow(),
    })
}

/// Keeps in `notes` every distinct `last_error` on `status`, in order.
async fn notes_of(status: Subscriber<MissionStatus>, notes: watch::Sender<Vec<String>>) {
    while let Ok(s) = status.recv_valid().await {
        let e = s.msg.last_error;
        notes.send_if_modified(|n| {
            let new = !e.is_empty() && n.last() != Some(&e);
            if new {
                n.push(e);
            }
            new
        });
    }
}

/// Holds the ground's liveliness `token` and, with `away`, undeclares it for that time, then
/// declares a second station's. Meanwhile it keeps in `held` how long the mission said `Holding`
/// and how far the vehicle (its true position) moved from where the hold began.
async fn ground_presence(
    bus: Bus,
    clock: Clock,
    id: Id,
    token: LivelinessToken,
    away: Option<GroundAway>,
    held: watch::Sender<Option<(f64, f64)>>,
) -> anyhow::Result<()> {
    let Some(away) = away else {
        let _token = token;
        return std::future::pending().await;
    };
    clock.sleep_until(secs_to_ns(away.from_s)).await;
    // Subscribed only now: a reliable queue nobody reads would in the end hold its publisher.
    let status = bus.subscriber(&keys::mission_status(&id)).await?;
    let truth = bus.subscriber(&keys::truth_pose(&id)).await?;
    token.undeclare().await?;
    let back = async {
        match away.back_s {
            Some(s) => clock.sleep_until(secs_to_ns(s)).await,
            None => std::future::pending().await,
        }
    };
    tokio::pin!(back);
    let (mut hold_from_ns, mut at, mut moved_m) = (None, None, 0.0_f64);
    loop {
        tokio::select! {
            biased;
            () = &mut back => break,
            s = status.recv_valid() => {
                let s = s?.msg;
                if s.phase == MissionPhase::Holding {
                    let now = s.header.stamp.as_ns();
                    let from = *hold_from_ns.get_or_insert(now);
                    held.send_replace(Some((ns_to_secs(now - from), moved_m)));
                }
            }
            p = truth.recv_valid() => if hold_from_ns.is_some() {
                let q = p?.msg.pose.position;
                let here = Vector3::new(q.x, q.y, q.z);
                moved_m = moved_m.max((here - *at.get_or_insert(here)).norm());
                held.send_modify(|h| if let Some(h) = h { h.1 = moved_m });
            },
        }
    }
    let _back = bus.liveliness_token(&keys::ground_alive(&Id::new("ground2")?)).await?;
    std::future::pending().await
}
