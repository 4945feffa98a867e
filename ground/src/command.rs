//! The executive's command as the paper's Figs. 7 and 8 colour a flight: take-off, exploration,
//! the inspection's two trajectories (the approach, then the square) and landing. One home for the
//! report's plots and the viewer's.

use uav_autonomy::executive::Behaviour;
use uav_protocol::msg::{ExecutiveState, MissionPhase};

/// What the executive has the drone do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Command {
    /// Not flying a mission.
    #[default]
    Idle,
    /// Taking off.
    TakeOff,
    /// Flying to and looking around exploration points.
    Exploration,
    /// The inspection's first trajectory: to the approach viewpoint, facing the spot.
    Approach,
    /// The inspection's second: the square with the heading locked on the spot.
    Square,
    /// Landing.
    Landing,
}

impl Command {
    /// The command in mission `phase` with the executive in `state` (its running behaviour tells
    /// the approach from the square).
    pub fn of(phase: MissionPhase, state: Option<&ExecutiveState>) -> Self {
        match phase {
            MissionPhase::TakingOff => Self::TakeOff,
            MissionPhase::Exploring => Self::Exploration,
            MissionPhase::Inspecting => {
                let behaviour = state.and_then(ExecutiveState::active).map(|n| n.behaviour.as_str());
                if behaviour == Some(Behaviour::InspectSquare.name()) { Self::Square } else { Self::Approach }
            }
            MissionPhase::Landing => Self::Landing,
            _ => Self::Idle,
        }
    }

    /// Its name in legends and entity paths.
    pub fn name(self) -> &'static str {
        match self {
            Self::Idle => "idle",
            Self::TakeOff => "take-off",
            Self::Exploration => "exploration",
            Self::Approach => "approach",
            Self::Square => "square",
            Self::Landing => "landing",
        }
    }

    /// Its colour (Okabe-Ito, distinguishable with colour blindness), RGB.
    pub fn rgb(self) -> [u8; 3] {
        match self {
            Self::Idle => [150, 150, 150],
            Self::TakeOff => [230, 159, 0],
            Self::Exploration => [0, 114, 178],
            Self::Approach => [213, 94, 0],
            Self::Square => [204, 121, 167],
            Self::Landing => [0, 158, 115],
        }
    }

    /// Its colour as CSS.
    pub fn css(self) -> String {
        let [r, g, b] = self.rgb();
        format!("#{r:02x}{g:02x}{b:02x}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use uav_protocol::msg::TaskNode;

    #[test]
    fn the_running_behaviour_tells_the_approach_from_the_square() {
        let running = |behaviour: &str| ExecutiveState {
            nodes: vec![TaskNode { id: 4, behaviour: behaviour.into(), ..TaskNode::default() }],
            active_node: 4,
            ..ExecutiveState::default()
        };
        let inspecting = |b: &str| Command::of(MissionPhase::Inspecting, Some(&running(b)));
        assert_eq!(inspecting("approach"), Command::Approach);
        assert_eq!(inspecting("inspect_square"), Command::Square);
        assert_eq!(Command::of(MissionPhase::Inspecting, None), Command::Approach);
        assert_eq!(Command::of(MissionPhase::Exploring, Some(&running("fly_to"))), Command::Exploration);
        assert_eq!(Command::Square.css(), "#cc79a7");
    }
}
