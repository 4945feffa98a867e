//! What the mission node decides itself, apart from the flight: the operator's commands, the ground
//! link and its policy, and the phase the status shows.
//!
//! The phase has two sources, each with one writer: the flight reports what it is doing (taking
//! off, exploring, inspecting, landing, done), and this state machine what the operator or the
//! lost-link policy said (held, or ended with a landing). The status shows [`Control::phase`] of
//! both, so a behaviour that starts while the drone is held cannot make the status forget the hold.

use std::collections::BTreeSet;

use uav_protocol::bus::Liveliness;
use uav_protocol::clock::ns_to_secs;
use uav_protocol::keys::Id;
use uav_protocol::msg::{CommandKind, MissionPhase};

use crate::config_mission::{GroundLost, MissionConfig};

/// Why the flight is held.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Hold {
    /// The operator said `hold`; only `resume` ends it.
    Operator,
    /// Every ground station went and the policy holds; a station coming back ends it.
    GroundLost,
}

/// What the node must do about a command.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(super) enum Verdict {
    /// Refused, with why.
    Refuse(String),
    /// Start the mission in the command.
    Start,
    /// End the running flight and land; the phase is `done` once down.
    EndAndLand { done: MissionPhase },
    /// Accepted with nothing more to do than the changed state (hold, resume).
    Accept(String),
}

/// What the ground link's policy asks for at a check.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum GroundAction {
    /// Held (the state changed already); tell the operator why.
    Held,
    /// End the mission and land.
    Land,
    /// Say that the drone goes on.
    Continue,
}

/// The ground stations alive, from their liveliness tokens.
#[derive(Debug, Default)]
pub(super) struct GroundLink {
    alive: BTreeSet<Id>,
    /// When the last one went (none if one is alive, or none was ever seen).
    lost_since_ns: Option<u64>,
    /// The lost-link action was taken for this loss.
    handled: bool,
}

impl GroundLink {
    /// Takes in a liveliness change; if this brought a ground back after a loss, how long it was
    /// lost, s.
    fn update(&mut self, event: Liveliness, now_ns: u64) -> Option<f64> {
        match event {
            Liveliness::Alive(g) => {
                self.alive.insert(g);
                self.handled = false;
                self.lost_since_ns.take().map(|t| ns_to_secs(now_ns.saturating_sub(t)))
            }
            Liveliness::Gone(g) => {
                self.alive.remove(&g);
                if self.alive.is_empty() && self.lost_since_ns.is_none() {
                    self.lost_since_ns = Some(now_ns);
                }
                None
            }
        }
    }

    /// A ground station is alive.
    pub fn ok(&self) -> bool {
        !self.alive.is_empty()
    }

    /// How long every ground has been gone, s.
    fn lost_for_s(&self, now_ns: u64) -> Option<f64> {
        self.lost_since_ns.map(|t| ns_to_secs(now_ns.saturating_sub(t)))
    }
}

/// The node's own state: one struct, written only by the node's loop.
#[derive(Debug, Default)]
pub(super) struct Control {
    held: Option<Hold>,
    /// The node ended the flight itself: landing, then landed or aborted.
    ended: Option<MissionPhase>,
    /// The ground stations.
    pub link: GroundLink,
}

/// Phases in which the drone flies a mission and can be held.
fn holdable(phase: MissionPhase) -> bool {
    matches!(phase, MissionPhase::TakingOff | MissionPhase::Exploring | MissionPhase::Inspecting)
}

impl Control {
    /// The phase to show, the flight reporting `flight`.
    pub fn phase(&self, flight: MissionPhase) -> MissionPhase {
        match (self.ended, self.held) {
            (Some(ended), _) => ended,
            (None, Some(_)) if holdable(flight) => MissionPhase::Holding,
            _ => flight,
        }
    }

    /// The flight must hold where it is.
    pub fn paused(&self) -> bool {
        self.held.is_some()
    }

    /// Decides `command`, a flight running (`busy`) that reports `flight`.
    pub fn command(&mut self, command: CommandKind, busy: bool, flight: MissionPhase) -> Verdict {
        let phase = self.phase(flight);
        match command {
            CommandKind::Start if busy => {
                Verdict::Refuse(format!("a mission is already running ({phase:?})"))
            }
            CommandKind::Start => Verdict::Start,
            CommandKind::Stop | CommandKind::Land => Verdict::EndAndLand { done: MissionPhase::Landed },
            CommandKind::Hold if phase == MissionPhase::Holding => {
                // The operator's hold outlasts the ground's return.
                self.held = Some(Hold::Operator);
                Verdict::Accept("already holding".into())
            }
            CommandKind::Hold if busy && holdable(phase) => {
                self.held = Some(Hold::Operator);
                Verdict::Accept("holding".into())
            }
            CommandKind::Hold => Verdict::Refuse(format!("nothing to hold: the mission is {phase:?}")),
            CommandKind::Resume if phase == MissionPhase::Holding => {
                self.held = None;
                Verdict::Accept(format!("going on ({:?})", self.phase(flight)))
            }
            CommandKind::Resume => Verdict::Refuse(format!("nothing to resume: the mission is {phase:?}")),
            CommandKind::Abort if busy => {
                // Held until the landing begins.
                self.held = Some(Hold::Operator);
                Verdict::EndAndLand { done: MissionPhase::Aborted }
            }
            CommandKind::Abort => Verdict::Refuse(format!("nothing to abort: the mission is {phase:?}")),
        }
    }

    /// A new mission starts: nothing held, nothing ended.
    pub fn started(&mut self) {
        self.held = None;
        self.ended = None;
    }

    /// The node is landing the drone itself (the flight has been stopped).
    pub fn landing(&mut self) {
        self.held = None;
        self.ended = Some(MissionPhase::Landing);
    }

    /// The node's landing is down: the phase is `done` (landed, aborted). A landing that fails
    /// leaves the phase at landing.
    pub fn landed(&mut self, done: MissionPhase) {
        self.ended = Some(done);
    }

    /// Takes in a ground station's liveliness change at `now_ns`; returns what to tell the operator
    /// when a hold for the ground's sake ended.
    pub fn ground_event(&mut self, event: Liveliness, now_ns: u64) -> Option<String> {
        let lost_s = self.link.update(event, now_ns)?;
        if self.held != Some(Hold::GroundLost) {
            return None;
        }
        self.held = None;
        tracing::info!("mission: a ground station is back after {lost_s:.1} s; going on");
        Some(format!("ground link lost for {lost_s:.1} s: held until a ground station came back"))
    }

    /// The lost-ground policy at `now_ns`, a flight running (`busy`) that reports `flight`: acts once
    /// per loss, after the configured grace.
    pub fn ground_check(
        &mut self,
        config: &MissionConfig,
        now_ns: u64,
        busy: bool,
        flight: MissionPhase,
    ) -> Option<GroundAction> {
        let lost = self.link.lost_for_s(now_ns).is_some_and(|s| s >= config.ground_lost_after_s);
        if !busy || !lost || self.link.handled {
            return None;
        }
        self.link.handled = true;
        match config.ground_lost {
            GroundLost::Continue => Some(GroundAction::Continue),
            GroundLost::Hold if self.held.is_none() && holdable(self.phase(flight)) => {
                self.held = Some(Hold::GroundLost);
                Some(GroundAction::Held)
            }
            GroundLost::Hold => None,
            GroundLost::Land => Some(GroundAction::Land),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use uav_protocol::clock::NS_PER_S;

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

    #[test]
    fn hold_and_resume_work_in_every_flying_phase_and_a_hold_survives_the_flight_moving_on() {
        for flight in [MissionPhase::TakingOff, MissionPhase::Exploring, MissionPhase::Inspecting] {
            let mut c = Control::default();
            assert_eq!(c.command(CommandKind::Hold, true, flight), Verdict::Accept("holding".into()));
            assert!(c.paused());
            assert_eq!(c.phase(flight), MissionPhase::Holding);
            // The behaviour running when the hold came ends and the next one starts: still held.
            assert_eq!(c.phase(MissionPhase::Inspecting), MissionPhase::Holding, "from {flight:?}");
            let resumed = c.command(CommandKind::Resume, true, MissionPhase::Inspecting);
            assert_eq!(resumed, Verdict::Accept("going on (Inspecting)".into()), "the flight's own phase");
            assert!(!c.paused());
        }
        let mut c = Control::default();
        assert!(matches!(c.command(CommandKind::Hold, true, MissionPhase::Landing), Verdict::Refuse(_)));
        assert!(matches!(c.command(CommandKind::Hold, false, MissionPhase::Idle), Verdict::Refuse(_)));
        assert!(matches!(c.command(CommandKind::Resume, true, MissionPhase::Exploring), Verdict::Refuse(_)));
        assert!(matches!(c.command(CommandKind::Start, true, MissionPhase::Exploring), Verdict::Refuse(_)));
    }

    #[test]
    fn a_flight_that_ends_while_held_shows_its_end() {
        let mut c = Control::default();
        c.command(CommandKind::Hold, true, MissionPhase::Exploring);
        assert_eq!(c.phase(MissionPhase::Failed), MissionPhase::Failed);
        assert!(matches!(c.command(CommandKind::Resume, false, MissionPhase::Failed), Verdict::Refuse(_)));
    }

    #[test]
    fn abort_holds_then_the_landing_owns_the_phase() {
        let mut c = Control::default();
        let verdict = c.command(CommandKind::Abort, true, MissionPhase::Inspecting);
        assert_eq!(verdict, Verdict::EndAndLand { done: MissionPhase::Aborted });
        assert!(c.paused(), "held until the landing begins");
        c.landing();
        assert_eq!(c.phase(MissionPhase::Inspecting), MissionPhase::Landing);
        c.landed(MissionPhase::Aborted);
        assert_eq!(c.phase(MissionPhase::Inspecting), MissionPhase::Aborted);
        c.started();
        assert_eq!(c.phase(MissionPhase::TakingOff), MissionPhase::TakingOff);
    }

    #[test]
    fn a_lost_ground_holds_once_and_its_return_releases_only_its_own_hold() {
        let config = MissionConfig { ground_lost: GroundLost::Hold, ground_lost_after_s: 2.0 };
        let g = Id::new("ground").unwrap();
        let mut c = Control::default();
        c.ground_event(Liveliness::Alive(g.clone()), 0);
        c.ground_event(Liveliness::Gone(g.clone()), NS_PER_S);
        let flight = MissionPhase::Exploring;
        assert_eq!(c.ground_check(&config, 2 * NS_PER_S, true, flight), None, "within the grace");
        assert_eq!(c.ground_check(&config, 3 * NS_PER_S, true, flight), Some(GroundAction::Held));
        assert_eq!(c.ground_check(&config, 4 * NS_PER_S, true, flight), None, "once per loss");
        assert_eq!(c.phase(flight), MissionPhase::Holding);
        assert!(c.ground_event(Liveliness::Alive(g.clone()), 5 * NS_PER_S).is_some());
        assert_eq!(c.phase(flight), MissionPhase::Exploring, "the ground is back");
        // The operator's hold during a loss is not lifted by the ground's return.
        c.ground_event(Liveliness::Gone(g.clone()), 6 * NS_PER_S);
        assert_eq!(c.ground_check(&config, 9 * NS_PER_S, true, flight), Some(GroundAction::Held));
        c.command(CommandKind::Hold, true, flight);
        assert_eq!(c.ground_event(Liveliness::Alive(g), 10 * NS_PER_S), None);
        assert_eq!(c.phase(flight), MissionPhase::Holding);
    }
}
