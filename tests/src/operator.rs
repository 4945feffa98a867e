//! An operator who holds the mission once in each of several moments and resumes it: while the
//! vehicle moves in a behaviour of the executive (`takeoff`, `fly_to`, `approach`,
//! `inspect_square`, ...) or as a capture is taken (`capture`). Each hold is measured on the simulator's truth: what the command
//! answered, what the status showed, how far the vehicle moved once the hold had settled.

use std::time::Duration;

use nalgebra::Vector3;
use tokio::sync::watch;
use uav_ground::control::ControlError;
use uav_protocol::clock::{Clock, ns_to_secs, secs_to_ns};
use uav_protocol::msg::{CommandKind, MissionPhase};
use uav_protocol::{Bus, Id, keys};

/// A behaviour's hold comes once the vehicle moves faster than this in it, m/s.
pub const MOVING_M_S: f64 = 0.15;
/// The vehicle counts as stopped below this speed, m/s.
pub const STOPPED_M_S: f64 = 0.05;
/// Longest a hold may take to stop the vehicle (a take-off climbs to its height first), s.
pub const STOP_WITHIN_S: f64 = 10.0;
/// How long the stopped vehicle is watched, s.
pub const WATCH_S: f64 = 5.0;
/// The trigger that holds as a capture is taken.
pub const CAPTURE: &str = "capture";

/// One hold and its resume.
#[derive(Debug, Clone, PartialEq)]
pub struct HeldIn {
    /// The behaviour (or `capture`) it came in.
    pub trigger: String,
    /// The hold's answer.
    pub hold: (bool, String),
    /// Every phase the status showed while held.
    pub shown: Vec<MissionPhase>,
    /// How long the vehicle took to stop, s (infinite if it did not within [`STOP_WITHIN_S`]).
    pub stop_s: f64,
    /// Farthest the true position moved from where it stopped, over [`WATCH_S`], m.
    pub moved_m: f64,
    /// The resume's answer, and the phase it gave.
    pub resume: (bool, String, MissionPhase),
}

/// The operator's command: its answer (accepted, reason, phase; the phase unknown when refused).
async fn send(bus: &Bus, id: &Id, command: CommandKind) -> anyhow::Result<(bool, String, MissionPhase)> {
    match uav_ground::control::send(bus, id, command, String::new(), 0, Duration::from_secs(30)).await {
        Ok(ack) => Ok((true, ack.reason, ack.phase)),
        Err(ControlError::Refused { reason, .. }) => Ok((false, reason, MissionPhase::Idle)),
        Err(e) => Err(e.into()),
    }
}

/// Holds once at each of `triggers` (in the order they occur), watches, resumes; the holds done so
/// far are kept in `report`. Runs until aborted.
pub async fn hold_in_each(
    bus: Bus,
    clock: Clock,
    id: Id,
    mut triggers: Vec<String>,
    report: watch::Sender<Vec<HeldIn>>,
) -> anyhow::Result<()> {
    let executive = bus.subscriber(&keys::executive(&id)).await?;
    let captures = bus.subscriber(&keys::capture(&id)).await?;
    let status = bus.subscriber(&keys::mission_status(&id)).await?;
    let truth = bus.subscriber(&keys::truth_pose(&id)).await?;
    let mut holding: Option<Holding> = None;
    let mut last: Option<(u64, Vector3<f64>)> = None;
    let mut active: Option<String> = None;
    loop {
        let resume_at = holding.as_ref().map(Holding::resume_at_ns);
        let resume = async {
            match resume_at {
                Some(t) => clock.sleep_until(t).await,
                None => std::future::pending().await,
            }
        };
        let mut trigger = None;
        tokio::select! {
            biased;
            () = resume => {
                let Some(Holding { mut held, .. }) = holding.take() else { continue };
                held.resume = send(&bus, &id, CommandKind::Resume).await?;
                report.send_modify(|r| r.push(held));
            }
            e = executive.recv_valid() => {
                let e = e?.msg;
                active = usize::try_from(e.active_node).ok().and_then(|i| e.nodes.get(i)).map(|n| n.behaviour.clone());
            }
            c = captures.recv_valid() => {
                c?;
                trigger = Some(CAPTURE.to_string());
            }
            s = status.recv_valid() => {
                let s = s?.msg;
                // Statuses sent before the hold may still be on their way.
                if let Some(h) = holding.as_mut() && s.header.stamp.as_ns() > h.since_ns
                    && h.held.shown.last() != Some(&s.phase)
                {
                    h.held.shown.push(s.phase);
                }
            }
            p = truth.recv_valid() => {
                let p = p?.msg;
                let (t, q) = (p.header.stamp.as_ns(), p.pose.position);
                let here = Vector3::new(q.x, q.y, q.z);
                if let Some((t0, before)) = last && t > t0 {
                    let speed = (here - before).norm() / ns_to_secs(t - t0);
                    match holding.as_mut() {
                        Some(h) => h.track(t, here, speed),
                        None if speed > MOVING_M_S => trigger.clone_from(&active),
                        None => {}
                    }
                }
                last = Some((t, here));
            }
        }
        let Some(t) = trigger else { continue };
        if holding.is_some() {
            continue;
        }
        let Some(i) = triggers.iter().position(|w| *w == t) else { continue };
        triggers.remove(i);
        let (accepted, reason, phase) = send(&bus, &id, CommandKind::Hold).await?;
        let held = HeldIn {
            trigger: t,
            hold: (accepted, reason),
            shown: vec![phase],
            stop_s: f64::INFINITY,
            moved_m: 0.0,
            resume: (false, String::new(), MissionPhase::Idle),
        };
        holding = Some(Holding { held, since_ns: clock.now_ns(), stopped: None });
    }
}

/// A hold in progress.
struct Holding {
    held: HeldIn,
    since_ns: u64,
    /// When and where the vehicle stopped.
    stopped: Option<(u64, Vector3<f64>)>,
}

impl Holding {
    /// When to resume: after the watch, or when the vehicle failed to stop in time.
    fn resume_at_ns(&self) -> u64 {
        match self.stopped {
            Some((t, _)) => t + secs_to_ns(WATCH_S),
            None => self.since_ns + secs_to_ns(STOP_WITHIN_S),
        }
    }

    /// The vehicle is at `here` at `t_ns`, moving at `speed_m_s`.
    fn track(&mut self, t_ns: u64, here: Vector3<f64>, speed_m_s: f64) {
        match self.stopped {
            None if speed_m_s < STOPPED_M_S => {
                self.stopped = Some((t_ns, here));
                self.held.stop_s = ns_to_secs(t_ns.saturating_sub(self.since_ns));
            }
            None => {}
            Some((_, at)) => self.held.moved_m = self.held.moved_m.max((here - at).norm()),
        }
    }
}
