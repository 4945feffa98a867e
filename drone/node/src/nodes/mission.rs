//! The mission node, exploration part: `start` on `uav/<id>/cmd` takes off, visits the world's
//! exploration points (the nearest remaining one next) through the navigator, and lands; `stop` and
//! `land` end it and land; `mission/status` reports the phase and progress at 2 Hz.
//!
//! `hold` stops the flight where it is and `resume` goes on (replanning from there); `abort` holds,
//! ends the mission and lands.
//!
//! Not yet here (issue 8): the executive's task tree and attentional regulation, inspection of
//! detected spots, missions from a file.

use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use nalgebra::Point3;
use tokio::sync::watch;
use uav_autonomy::map::MapParams;
use uav_autonomy::world::World;
use uav_protocol::clock::{NS_PER_S, secs_to_ns};
use uav_protocol::keys::{self, Id};
use uav_protocol::msg::{
    CommandKind, FcCommand, FcCommandAck, FcCommandKind, Header, MissionCommandAck, MissionPhase,
    MissionStatus,
};
use uav_protocol::{Bus, BusError, Clock};

use super::navigator::{NavConfig, Navigator};

/// Takeoff height before exploring, m.
const TAKEOFF_M: f64 = 1.5;

#[derive(Debug, Clone, Default)]
struct Progress {
    phase: MissionPhase,
    reached: u32,
    distance_m: f64,
    started_ns: u64,
    last_error: String,
    plans: u32,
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

/// What a flight needs of the node.
#[derive(Clone)]
struct Ctx {
    id: Id,
    bus: Bus,
    clock: Clock,
    world: World,
    map: MapParams,
    nav: NavConfig,
}

/// The exploration flight: takeoff, every point nearest-first, landing.
async fn explore(ctx: Ctx, progress: Arc<Mutex<Progress>>, pause: watch::Receiver<bool>) {
    let Ctx { id, bus, clock, world, map, nav } = ctx;
    let set = |phase| lock(&progress).phase = phase;
    let fail = |e: String| {
        let mut p = lock(&progress);
        p.last_error = e;
        p.phase = MissionPhase::Failed;
    };
    set(MissionPhase::TakingOff);
    if let Err(e) = fc(&bus, &id, FcCommandKind::Takeoff, TAKEOFF_M).await {
        return fail(format!("takeoff: {e}"));
    }
    let mut navigator = match Navigator::new(id.clone(), bus.clone(), clock, nav, world.bounds, map).await {
        Ok(n) => n,
        Err(e) => return fail(e.to_string()),
    };
    navigator.set_pause(pause);
    set(MissionPhase::Exploring);
    let mut remaining: Vec<Point3<f64>> = world.exploration_points.iter().map(|p| Point3::from(*p)).collect();
    // A point the planner could not reach is tried once more after the others (the map will have
    // grown by then), then skipped with the reason.
    let mut deferred: Vec<Point3<f64>> = Vec::new();
    let mut second_round = false;
    let mut here: Option<Point3<f64>> = None;
    loop {
        if remaining.is_empty() {
            if second_round || deferred.is_empty() {
                break;
            }
            remaining = std::mem::take(&mut deferred);
            second_round = true;
        }
        // The nearest remaining point next (the first one from the start).
        let next = here.map_or(0, |h| {
            (0..remaining.len())
                .min_by(|&a, &b| (remaining[a] - h).norm().total_cmp(&(remaining[b] - h).norm()))
                .unwrap_or(0)
        });
        let goal = remaining.remove(next);
        if let Err(e) = navigator.fly_to(&goal).await {
            if second_round {
                lock(&progress).last_error =
                    format!("exploration point ({:.1}, {:.1}, {:.1}) skipped: {e}", goal.x, goal.y, goal.z);
            } else {
                deferred.push(goal);
            }
            continue;
        }
        let mut p = lock(&progress);
        p.reached += 1;
        p.distance_m += here.map_or(0.0, |h| (goal - h).norm());
        p.plans = navigator.report.plans;
        here = Some(goal);
    }
    set(MissionPhase::Landing);
    match fc(&bus, &id, FcCommandKind::Land, 0.0).await {
        Ok(()) => set(MissionPhase::Completed),
        Err(e) => fail(format!("landing: {e}")),
    }
}

/// Runs the mission node for drone `id` in `world` until `shutdown`.
pub async fn run(
    id: Id,
    world: World,
    map: MapParams,
    nav: NavConfig,
    bus: Bus,
    clock: Clock,
    mut shutdown: watch::Receiver<bool>,
) -> Result<(), BusError> {
    let commands = bus.queryable(&keys::cmd(&id)).await?;
    let mut status = bus.publisher(&keys::mission_status(&id)).await?;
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
            request = commands.recv() => {
                let Ok((cmd, request)) = request else { break };
                let phase = lock(&progress).phase;
                let busy = flight.as_ref().is_some_and(|f| !f.is_finished());
                let (accepted, reason) = match cmd.command {
                    CommandKind::Start if busy => (false, format!("a mission is already running ({phase:?})")),
                    CommandKind::Start if !cmd.mission.is_empty() => (false, "missions from a file are not supported yet: send an empty mission to explore the world's points".into()),
                    CommandKind::Start => {
                        *lock(&progress) = Progress { started_ns: clock.now_ns(), ..Progress::default() };
                        pause.send_replace(false);
                        let ctx = Ctx { id: id.clone(), bus: bus.clone(), clock: clock.clone(), world: world.clone(), map: map.clone(), nav: nav.clone() };
                        flight = Some(tokio::spawn(explore(ctx, progress.clone(), pause_rx.clone())));
                        (true, "exploring the world's points".into())
                    }
                    CommandKind::Stop | CommandKind::Land => match end_and_land(&mut flight, &progress, &bus, &id, MissionPhase::Landed).await {
                        Ok(()) => (true, "landed".into()),
                        Err(e) => (false, format!("landing refused: {e}")),
                    },
                    CommandKind::Hold if busy && phase == MissionPhase::Exploring => {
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
                let p = lock(&progress).clone();
                let elapsed_s = if p.started_ns == 0 { 0.0 } else { (clock.now_ns() - p.started_ns) as f64 / NS_PER_S as f64 };
                let msg = MissionStatus {
                    header: Header::new(clock.now_ns(), ""),
                    phase: p.phase,
                    mission_name: format!("explore {}", world.name),
                    exploration_points_reached: p.reached,
                    exploration_points_total: total,
                    distance_m: p.distance_m,
                    elapsed_s,
                    last_error: p.last_error,
                    plans_onboard: p.plans,
                    ..MissionStatus::default()
                };
                status.put(&msg).await?;
            }
        }
    }
    if let Some(f) = flight {
        f.abort();
    }
    Ok(())
}
