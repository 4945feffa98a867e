//! Mission control: `start`, `stop`, `abort`, `hold`, `resume`, `land` sent to a drone's
//! `uav/<id>/cmd` service, acknowledged, with a timeout and a clear message when the drone does not
//! answer or refuses.
//!
//! A command-line session is fresh: it has not heard any drone yet. So the drone is picked only
//! after discovery (the drones' liveliness tokens, asked until two answers agree or
//! [`DISCOVERY`] passes; deciding at once, `start` once said no drone was alive just after
//! `status` had listed it), and a drone that is not on the network is told apart from one that is
//! there and does not answer.

use std::time::Duration;

use uav_protocol::keys::{self, Key};
use uav_protocol::msg::{CommandKind, Header, MissionCommand, MissionCommandAck};
use uav_protocol::{Bus, Id};

/// Why a command did not go through.
#[derive(Debug, thiserror::Error)]
pub enum ControlError {
    /// No drone on the network.
    #[error("no drone is alive on the network (check `uav-ground status`)")]
    NoDrone,
    /// Several drones and none chosen.
    #[error("several drones are alive ({0}): choose one with --drone ID")]
    Ambiguous(String),
    /// The chosen drone has no liveliness token on the network.
    #[error("drone {id} is not on the network (alive: {alive}; waited {waited_s} s for it)")]
    NotOnNetwork {
        /// The drone.
        id: String,
        /// The drones that are.
        alive: String,
        /// How long discovery waited, s.
        waited_s: f64,
    },
    /// No answer in time.
    #[error("drone {id} did not answer {command:?} within {timeout_s} s ({reason})")]
    NoAnswer {
        /// The drone.
        id: String,
        /// The command.
        command: CommandKind,
        /// The timeout, s.
        timeout_s: f64,
        /// The last error seen.
        reason: String,
    },
    /// Refused, with the drone's reason.
    #[error("drone {id} refused {command:?}: {reason}")]
    Refused {
        /// The drone.
        id: String,
        /// The command.
        command: CommandKind,
        /// Its reason.
        reason: String,
    },
    /// Bad input.
    #[error("{0}")]
    Input(String),
}

/// How long a fresh session listens for the drones before it decides who is there.
pub const DISCOVERY: Duration = Duration::from_secs(3);

/// The drones alive on the network, once discovery has settled: liveliness asked until two
/// answers in a row agree on at least one drone, or until `window` (then the last answer).
pub async fn discover(bus: &Bus, window: Duration) -> Result<Vec<Id>, ControlError> {
    let start = tokio::time::Instant::now();
    let mut last: Option<Vec<Id>> = None;
    loop {
        let alive = bus
            .alive(&Key::all(&keys::DRONE_ALIVE), Duration::from_millis(500))
            .await
            .map_err(|e| ControlError::Input(e.to_string()))?;
        if (!alive.is_empty() && last.as_ref() == Some(&alive)) || start.elapsed() >= window {
            return Ok(alive);
        }
        last = Some(alive);
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}

/// The drone to talk to: `chosen` if it is on the network, or the only one alive.
pub async fn pick_drone(bus: &Bus, chosen: Option<&str>) -> Result<Id, ControlError> {
    let chosen = chosen
        .map(|id| Id::new(id).map_err(|e| ControlError::Input(format!("--drone {id}: {e}"))))
        .transpose()?;
    let start = tokio::time::Instant::now();
    let alive = loop {
        let alive = discover(bus, DISCOVERY.saturating_sub(start.elapsed())).await?;
        // A chosen drone may be discovered after others: listen on for it until the window ends.
        match &chosen {
            Some(id) if !alive.contains(id) && start.elapsed() < DISCOVERY => {
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
            _ => break alive,
        }
    };
    let listed = || alive.iter().map(ToString::to_string).collect::<Vec<_>>().join(", ");
    match (chosen, alive.as_slice()) {
        (Some(id), _) if alive.contains(&id) => Ok(id),
        (Some(id), _) => Err(ControlError::NotOnNetwork {
            id: id.to_string(),
            alive: if alive.is_empty() { "none".into() } else { listed() },
            waited_s: DISCOVERY.as_secs_f64(),
        }),
        (None, []) => Err(ControlError::NoDrone),
        (None, [one]) => Ok(one.clone()),
        (None, _) => Err(ControlError::Ambiguous(listed())),
    }
}

/// Sends `command` to drone `id` and waits up to `timeout` for its acknowledgement; a service not
/// yet known to this fresh session is asked again until then.
pub async fn send(
    bus: &Bus,
    id: &Id,
    command: CommandKind,
    mission: String,
    sequence: u64,
    timeout: Duration,
) -> Result<MissionCommandAck, ControlError> {
    let msg =
        MissionCommand { header: Header::default(), command, mission, issuer: "ground".into(), sequence };
    let start = tokio::time::Instant::now();
    let mut reason = String::from("no reply");
    while start.elapsed() < timeout {
        let left = timeout.saturating_sub(start.elapsed()).max(Duration::from_millis(100));
        match bus.query(&keys::cmd(id), &msg, left).await {
            Ok(ack) if ack.accepted => return Ok(ack),
            Ok(ack) => return Err(ControlError::Refused { id: id.to_string(), command, reason: ack.reason }),
            Err(e) => {
                reason = e.to_string();
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
        }
    }
    Err(ControlError::NoAnswer { id: id.to_string(), command, timeout_s: timeout.as_secs_f64(), reason })
}
