//! Mission control: `start`, `stop`, `abort`, `hold`, `resume`, `land` sent to a drone's
//! `uav/<id>/cmd` service, acknowledged, with a timeout and a clear message when the drone does not
//! answer or refuses.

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

/// The drone to talk to: `chosen`, or the only one alive.
pub async fn pick_drone(bus: &Bus, chosen: Option<&str>) -> Result<Id, ControlError> {
    if let Some(id) = chosen {
        return Id::new(id).map_err(|e| ControlError::Input(format!("--drone {id}: {e}")));
    }
    let alive = bus
        .alive(&Key::all(&keys::DRONE_ALIVE), Duration::from_secs(1))
        .await
        .map_err(|e| ControlError::Input(e.to_string()))?;
    match alive.as_slice() {
        [] => Err(ControlError::NoDrone),
        [one] => Ok(one.clone()),
        many => {
            Err(ControlError::Ambiguous(many.iter().map(ToString::to_string).collect::<Vec<_>>().join(", ")))
        }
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
