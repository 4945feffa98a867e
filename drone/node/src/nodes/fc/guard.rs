//! The fc node's decisions, apart from its I/O: which poses are new, which setpoints reach the
//! autopilot, which commands may run, when the pose counts as stale and the safety action is taken,
//! and when the state goes out. Telemetry, setpoints, commands and time go in; verdicts come out.
//! The node's shell (`super::run`) does the MAVLink and the Zenoh; this state machine is tested on
//! simulated time alone.

use nalgebra::Vector3;
use uav_autonomy::world::Bounds;
use uav_fc::client::Telemetry;
use uav_protocol::clock::{NS_PER_S, StampNs, secs_to_ns};
use uav_protocol::msg::{FcCommand, FcCommandKind, FcState, FlightMode, Header, LandedState, Setpoint};

use super::SAFETY_ACTION;
use super::geofence::check_geofence;
use crate::config::{FcConfig, SafetyAction};

/// Safety checks run at this rate, Hz (a stale pose is caught within stale_pose_s + 1/rate).
const SAFETY_RATE_HZ: f64 = 50.0;
/// After the link comes back, how long fresh poses get to arrive before the stale check resumes, s.
const RECONNECT_GRACE_S: f64 = 0.2;
/// Take-off heights accepted at all, m (a geofence lowers the top to its ceiling less its margin).
const TAKEOFF_RANGE_M: (f64, f64) = (0.3, 50.0);

/// What a check found due.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(super) struct Due {
    /// Take this safety action now: interrupt the running operation and run it.
    pub take: Option<SafetyAction>,
    /// Publish the state now.
    pub publish_state: bool,
    /// No PX4 heartbeat for this long, s (since the node began, or since the link was lost): say
    /// what it is waiting for, as MAVProxy does, every [`SILENT_NOTE_S`].
    pub silent_s: Option<u64>,
}

/// How often a node without a PX4 link says it is still waiting, s.
pub(super) const SILENT_NOTE_S: u64 = 5;

/// The fc node's state: one struct, one writer (the node's loop).
#[derive(Debug)]
pub(super) struct FcGuard {
    stale_pose_ns: u64,
    stale_action: SafetyAction,
    geofence: Option<Bounds>,
    geofence_margin_m: f64,
    safety_period_ns: u64,
    state_period_ns: u64,
    /// Stamp of the newest pose published.
    last_pose_ns: StampNs,
    /// The pose went stale and the safety action was taken: the executive's setpoints are dropped
    /// until a new command.
    overridden: bool,
    /// Why the last setpoint was refused, or the safety action's words; shown in the state.
    refusal: String,
    was_connected: bool,
    /// When the link (re)appeared: poses from before an outage are old by nature, so the stale
    /// check waits for fresh ones.
    connected_since_ns: StampNs,
    next_safety_ns: StampNs,
    next_state_ns: StampNs,
    /// Since when no heartbeat has come (the start, or the loss of the link), and the next note.
    silent_since_ns: StampNs,
    next_silent_note_ns: StampNs,
}

impl FcGuard {
    /// A guard for `config` and `geofence`, with its first checks due at `now_ns`.
    pub fn new(config: &FcConfig, geofence: Option<Bounds>, now_ns: StampNs) -> Self {
        Self {
            stale_pose_ns: secs_to_ns(config.stale_pose_s),
            stale_action: config.stale_action,
            geofence,
            geofence_margin_m: config.geofence_margin_m,
            safety_period_ns: secs_to_ns(1.0 / SAFETY_RATE_HZ),
            state_period_ns: secs_to_ns(1.0 / config.state_rate_hz),
            last_pose_ns: 0,
            overridden: false,
            refusal: String::new(),
            was_connected: false,
            connected_since_ns: 0,
            next_safety_ns: now_ns,
            next_state_ns: now_ns,
            silent_since_ns: now_ns,
            next_silent_note_ns: now_ns + SILENT_NOTE_S * NS_PER_S,
        }
    }

    /// When the next check is due.
    pub fn wake_ns(&self) -> StampNs {
        self.next_safety_ns.min(self.next_state_ns)
    }

    /// The stamp of the telemetry's pose if it is whole and newer than the last one published.
    pub fn fresh_pose(&mut self, t: &Telemetry) -> Option<StampNs> {
        match (t.position, t.attitude) {
            (Some((_, stamp)), Some(_)) if stamp > self.last_pose_ns => {
                self.last_pose_ns = stamp;
                Some(stamp)
            }
            _ => None,
        }
    }

    /// Whether the executive's setpoint goes to the autopilot, the vehicle being at `here`: not while
    /// a safety action owns the vehicle, nor outside the geofence (logged once per reason).
    pub fn admit_setpoint(&mut self, sp: &Setpoint, here: Option<Vector3<f64>>) -> bool {
        if self.overridden {
            return false;
        }
        match check_geofence(sp, here, self.geofence.as_ref(), self.geofence_margin_m) {
            Ok(()) => true,
            Err(why) => {
                if self.refusal != why {
                    tracing::warn!("fc: setpoint refused: {why}");
                }
                self.refusal = why;
                false
            }
        }
    }

    /// Whether flight command `cmd` may run with the vehicle `here`: not while a safety action is
    /// running, and a take-off only by a height within `TAKEOFF_RANGE_M` that keeps it under the
    /// geofence's ceiling less its margin. A command that may lifts the safety override (the
    /// executive or the operator has taken the vehicle back); a refused one leaves it.
    pub fn admit_command(
        &mut self,
        cmd: &FcCommand,
        here: Option<Vector3<f64>>,
        safety_running: bool,
    ) -> Result<(), String> {
        if safety_running {
            return Err("a safety action is in progress".into());
        }
        if cmd.command == FcCommandKind::Takeoff {
            let (lo, hi) = TAKEOFF_RANGE_M;
            // The take-off height is above where the vehicle is.
            let floor_z = here.map_or(0.0, |p| p.z);
            let ceiling =
                self.geofence.as_ref().map_or(hi, |f| hi.min(f.max[2] - self.geofence_margin_m - floor_z));
            if !(lo..=ceiling).contains(&cmd.altitude_m) {
                return Err(format!(
                    "take-off by {} m refused: it must be within {lo}..={ceiling:.2} m (up to the geofence's ceiling less its margin)",
                    cmd.altitude_m
                ));
            }
        }
        if std::mem::take(&mut self.overridden) {
            self.refusal.clear();
        }
        Ok(())
    }

    /// The checks due at `now_ns` with telemetry `t`: a link change (state published at once), a pose
    /// gone stale in flight (the safety action taken, once, and the state published).
    pub fn check(&mut self, now_ns: StampNs, t: &Telemetry) -> Due {
        let mut due = Due::default();
        if now_ns >= self.next_safety_ns {
            self.next_safety_ns = now_ns + self.safety_period_ns;
            if t.connected != self.was_connected {
                // Link changes are news: publish the state now rather than at the next period.
                self.next_state_ns = now_ns;
                self.connected_since_ns = now_ns;
                if t.connected {
                    tracing::info!("fc: PX4 connected");
                } else if self.was_connected {
                    tracing::error!("fc: PX4 link lost (no heartbeat for 3 s)");
                    self.silent_since_ns = now_ns;
                    self.next_silent_note_ns = now_ns + SILENT_NOTE_S * NS_PER_S;
                }
                self.was_connected = t.connected;
            }
            let settled = now_ns.saturating_sub(self.connected_since_ns)
                > self.stale_pose_ns + secs_to_ns(RECONNECT_GRACE_S);
            if !self.overridden && settled && flying(t) && pose_age_ns(t) > self.stale_pose_ns {
                tracing::error!(
                    "fc: pose stale for {:.2} s while flying; {:?}",
                    pose_age_ns(t) as f64 / NS_PER_S as f64,
                    self.stale_action
                );
                self.overridden = true;
                self.refusal = format!("pose stale: {SAFETY_ACTION}");
                self.next_state_ns = now_ns;
                due.take = Some(self.stale_action);
            }
        }
        if !t.connected && now_ns >= self.next_silent_note_ns {
            self.next_silent_note_ns = now_ns + SILENT_NOTE_S * NS_PER_S;
            due.silent_s = Some(now_ns.saturating_sub(self.silent_since_ns) / NS_PER_S);
        }
        if now_ns >= self.next_state_ns {
            self.next_state_ns = now_ns + self.state_period_ns;
            due.publish_state = true;
        }
        due
    }

    /// The state to publish at `now_ns`: the autopilot's, with this node's refusal or safety action.
    pub fn state(&self, now_ns: StampNs, t: &Telemetry) -> FcState {
        FcState {
            header: Header::new(now_ns, ""),
            connected: t.connected,
            armed: t.armed,
            mode: t.mode.map_or(FlightMode::Unknown, uav_fc::modes::Px4Mode::flight_mode),
            custom_mode: t.custom_mode,
            landed_state: t.landed_state,
            battery_voltage_v: t.battery_voltage_v,
            battery_remaining: t.battery_remaining,
            offboard_signal_ok: t.mode == Some(uav_fc::modes::Px4Mode::Offboard),
            failsafe: t.failsafe,
            estimator_reset_counter: t.reset_counter,
            link_rtt_ms: t.rtt_ns.map_or(f32::NAN, |ns| ns as f32 / 1e6),
            status_text: if self.refusal.is_empty() {
                t.status_text.clone()
            } else {
                format!("{}; PX4: {}", self.refusal, t.status_text)
            },
        }
    }
}

/// In the air: connected, armed and not on the ground.
pub(super) fn flying(t: &Telemetry) -> bool {
    t.connected && t.armed && t.landed_state != LandedState::OnGround
}

/// How old the pose is compared with the autopilot's other messages: an estimate freeze is a pose
/// that stops while PX4 keeps talking. Measured against our clock instead, a stall of this process
/// (or a sped-up simulation outrunning it) would look like a freeze; and a silent link is the
/// link-loss check's business. On the autopilot's clock when it stamps its messages, else since the
/// pose's arrival on ours.
fn pose_age_ns(t: &Telemetry) -> u64 {
    t.estimate_age_ns()
        .or_else(|| t.position.map(|(_, stamp)| t.last_message_ns.saturating_sub(stamp)))
        .unwrap_or(u64::MAX)
}

#[cfg(test)]
mod tests {
    use nalgebra::UnitQuaternion;

    use super::*;
    use crate::config::RawDroneConfig;

    const MS: u64 = 1_000_000;

    fn config() -> FcConfig {
        uav_protocol::config::load_validated::<RawDroneConfig>(None).unwrap().fc
    }

    /// In the air at 1.5 m, its pose measured at `pose_ns` and the autopilot's clock at `now_ns`.
    fn flying_at(pose_ns: StampNs, now_ns: StampNs) -> Telemetry {
        Telemetry {
            connected: true,
            armed: true,
            landed_state: LandedState::InAir,
            position: Some((Vector3::new(2.0, 2.0, 1.5), pose_ns)),
            attitude: Some((UnitQuaternion::identity(), pose_ns)),
            last_message_ns: now_ns,
            autopilot_time_us: now_ns / 1000,
            position_time_us: Some(pose_ns / 1000),
            ..Telemetry::default()
        }
    }

    /// Steps the guard every millisecond from `from_ns` to `to_ns` with the pose frozen at
    /// `pose_ns` (fresh if `None`); returns when the safety action was taken, if it was.
    fn run(guard: &mut FcGuard, from_ns: u64, to_ns: u64, pose_ns: Option<u64>) -> Option<u64> {
        let mut taken = None;
        for now in (from_ns..=to_ns).step_by(MS as usize) {
            let t = flying_at(pose_ns.unwrap_or(now), now);
            if guard.check(now, &t).take.is_some() {
                assert!(taken.is_none(), "the safety action is taken once");
                taken = Some(now);
            }
        }
        taken
    }

    #[test]
    fn a_frozen_pose_in_flight_takes_the_safety_action_once_within_the_threshold_and_a_period() {
        let config = config();
        let mut guard = FcGuard::new(&config, None, 0);
        assert_eq!(run(&mut guard, 0, 2000 * MS, None), None, "a fresh pose is never stale");
        let frozen = 2000 * MS;
        let taken = run(&mut guard, 2001 * MS, 4000 * MS, Some(frozen)).expect("the freeze is caught");
        let late_ns = taken - frozen;
        let bound = secs_to_ns(config.stale_pose_s) + secs_to_ns(1.0 / SAFETY_RATE_HZ);
        assert!(late_ns > secs_to_ns(config.stale_pose_s) && late_ns <= bound, "caught after {late_ns} ns");
        let state = guard.state(taken, &flying_at(frozen, taken));
        assert!(state.status_text.contains(SAFETY_ACTION), "{}", state.status_text);
        let sp = uav_fc::flight::hold_setpoint(Vector3::new(2.0, 2.0, 1.5), 0.0, taken);
        assert!(!guard.admit_setpoint(&sp, None), "the executive's setpoints are dropped meanwhile");
        let land = FcCommand { header: Header::default(), command: FcCommandKind::Land, altitude_m: 0.0 };
        assert_eq!(guard.admit_command(&land, None, true), Err("a safety action is in progress".to_string()));
        assert_eq!(
            guard.admit_command(&land, None, false),
            Ok(()),
            "once it is done a command takes the vehicle back"
        );
        assert!(guard.admit_setpoint(&sp, None));
        assert!(!guard.state(taken, &flying_at(taken, taken)).status_text.contains(SAFETY_ACTION));
    }

    #[test]
    fn the_stale_check_waits_for_fresh_poses_after_the_link_comes_back() {
        let config = config();
        let mut guard = FcGuard::new(&config, None, 0);
        // The link appears with a pose from long ago (before an outage): not a freeze yet.
        let old = 0;
        let t0 = 10_000 * MS;
        let grace = secs_to_ns(config.stale_pose_s + RECONNECT_GRACE_S);
        assert_eq!(run(&mut guard, t0, t0 + grace, Some(old)), None, "within the grace");
        assert!(run(&mut guard, t0 + grace + MS, t0 + grace + 100 * MS, Some(old)).is_some(), "after it");
    }

    #[test]
    fn on_the_ground_a_frozen_pose_is_no_emergency() {
        let mut guard = FcGuard::new(&config(), None, 0);
        let mut t = flying_at(0, 0);
        t.landed_state = LandedState::OnGround;
        for now in (0..3000 * MS).step_by(MS as usize) {
            t.last_message_ns = now;
            t.autopilot_time_us = now / 1000;
            assert_eq!(guard.check(now, &t).take, None);
        }
    }

    #[test]
    fn the_state_goes_out_at_its_rate_and_at_once_on_a_link_change() {
        let config = config();
        let mut guard = FcGuard::new(&config, None, 0);
        let period = secs_to_ns(1.0 / config.state_rate_hz);
        let mut t = Telemetry::default();
        let mut published = Vec::new();
        for now in (0..=3 * period).step_by(MS as usize) {
            if now == period + period / 2 {
                t.connected = true;
            }
            if guard.check(now, &t).publish_state {
                published.push(now);
            }
            assert!(guard.wake_ns() > now, "the next wake is ahead");
        }
        let link_change = period + period / 2;
        assert_eq!(published, vec![0, period, link_change, link_change + period], "at {period} ns");
    }

    #[test]
    fn without_a_heartbeat_it_says_so_every_five_seconds_until_the_link_is_up() {
        let mut guard = FcGuard::new(&config(), None, 0);
        let mut t = Telemetry::default();
        let mut notes = Vec::new();
        for now in (0..=40 * NS_PER_S).step_by((20 * MS) as usize) {
            t.connected = (12 * NS_PER_S..25 * NS_PER_S).contains(&now);
            if let Some(s) = guard.check(now, &t).silent_s {
                notes.push((now / NS_PER_S, s));
            }
        }
        // 5 and 10 s without a link; none while it is up; again 5 and 10 s after it was lost.
        assert_eq!(notes, vec![(5, 5), (10, 10), (30, 5), (35, 10), (40, 15)]);
    }

    #[test]
    fn a_pose_goes_out_once_and_only_whole() {
        let mut guard = FcGuard::new(&config(), None, 0);
        let mut t = flying_at(5 * MS, 5 * MS);
        assert_eq!(guard.fresh_pose(&t), Some(5 * MS));
        assert_eq!(guard.fresh_pose(&t), None, "the same pose twice");
        t.attitude = None;
        t.position = Some((Vector3::zeros(), 6 * MS));
        assert_eq!(guard.fresh_pose(&t), None, "no attitude yet");
    }

    #[test]
    fn a_setpoint_outside_the_geofence_is_refused_and_shown_in_the_state() {
        let fence = Bounds { min: [0.0, 0.0, 0.0], max: [5.0, 5.0, 3.0] };
        let mut guard = FcGuard::new(&config(), Some(fence), 0);
        let outside = uav_fc::flight::hold_setpoint(Vector3::new(9.0, 2.0, 1.5), 0.0, 0);
        assert!(!guard.admit_setpoint(&outside, None));
        let text = guard.state(0, &Telemetry::default()).status_text;
        assert!(text.contains("geofence"), "{text}");
        let inside = uav_fc::flight::hold_setpoint(Vector3::new(2.0, 2.0, 1.5), 0.0, 0);
        assert!(guard.admit_setpoint(&inside, None));
    }

    #[test]
    fn a_take_off_above_the_geofence_ceiling_is_refused_with_the_reason() {
        let fence = Bounds { min: [0.0, 0.0, 0.0], max: [5.0, 5.0, 3.0] };
        let takeoff =
            |m: f64| FcCommand { header: Header::default(), command: FcCommandKind::Takeoff, altitude_m: m };
        let mut guard = FcGuard::new(&config(), Some(fence), 0);
        let why = guard.admit_command(&takeoff(50.0), None, false).unwrap_err();
        assert!(why.contains("take-off by 50 m refused") && why.contains("2.70"), "{why}");
        let up_there = Some(Vector3::new(2.0, 2.0, 2.0));
        assert!(guard.admit_command(&takeoff(1.5), up_there, false).is_err(), "1.5 m above 2 m is 3.5 m");
        assert!(guard.admit_command(&takeoff(0.1), None, false).is_err(), "below the lowest");
        assert!(guard.admit_command(&takeoff(f64::NAN), None, false).is_err(), "not a number");
        assert_eq!(guard.admit_command(&takeoff(1.5), None, false), Ok(()));
        let mut unfenced = FcGuard::new(&config(), None, 0);
        assert_eq!(unfenced.admit_command(&takeoff(50.0), None, false), Ok(()), "no world: PX4's own limit");
        assert!(unfenced.admit_command(&takeoff(51.0), None, false).is_err());
    }
}
