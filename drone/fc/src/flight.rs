//! Flight operations on a PX4 link, each a small state machine that says which step failed and why:
//! offboard start (stream first, switch, verify in the heartbeat), arm, take off through offboard
//! (works indoors without a global position), land (AUTO.LAND, wait for the auto-disarm), hold
//! (AUTO.LOITER, or an offboard hold where PX4 cannot hold).

use mavlink::dialects::common::MavCmd;
use nalgebra::Vector3;
use uav_protocol::StampNs;
use uav_protocol::clock::{NS_PER_S, secs_to_ns};
use uav_protocol::msg::{Header, LandedState, Setpoint};

use crate::client::{CommandOutcome, Telemetry, params2};
use crate::link::{Fc, LinkError};
use crate::modes::Px4Mode;

/// The step of an operation that failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// Waiting for the autopilot's heartbeat.
    Connect,
    /// Waiting for a position estimate.
    Position,
    /// Streaming setpoints before the switch.
    Stream,
    /// DO_SET_MODE.
    SetMode(Px4Mode),
    /// Waiting for the heartbeat to show the mode.
    VerifyMode(Px4Mode),
    /// ARM.
    Arm,
    /// DISARM.
    Disarm,
    /// Setting a parameter.
    Param,
    /// Climbing to the takeoff altitude.
    Climb,
    /// Descending and waiting for the auto-disarm.
    Touchdown,
}

/// Why an operation failed.
#[derive(Debug, thiserror::Error)]
pub enum FlightError {
    /// The autopilot refused a command.
    #[error("{step:?}: PX4 answered {outcome}{}", if reason.is_empty() { String::new() } else { format!(" ({reason})") })]
    Refused {
        /// Where.
        step: Step,
        /// The ack.
        outcome: CommandOutcome,
        /// The autopilot's last STATUSTEXT.
        reason: String,
    },
    /// A condition did not come true in time.
    #[error("{step:?}: not done after {timeout_s:.1} s")]
    Timeout {
        /// Where.
        step: Step,
        /// How long we waited.
        timeout_s: f64,
    },
    /// The link task stopped.
    #[error(transparent)]
    Link(#[from] LinkError),
}

/// A hold setpoint at `position` with heading `yaw_rad` (position and yaw controlled, the rest NaN).
pub fn hold_setpoint(position: Vector3<f64>, yaw_rad: f64, stamp_ns: StampNs) -> Setpoint {
    let nan = Vector3::repeat(f64::NAN);
    Setpoint {
        header: Header::new(stamp_ns, "world"),
        position: position.into(),
        velocity: nan.into(),
        acceleration: nan.into(),
        yaw_rad,
        yaw_rate_rad_s: f64::NAN,
    }
}

/// How a hold is kept.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hold {
    /// PX4's AUTO.LOITER: PX4 holds on its own.
    Px4,
    /// An offboard hold point: it lasts only while this link keeps streaming.
    Offboard,
}

/// How long PX4 must see the stream before the switch to offboard, ns (its proof of life).
const STREAM_BEFORE_SWITCH_NS: u64 = NS_PER_S;
/// Retries of a TEMPORARILY_REJECTED mode switch, 0.5 s apart.
const MODE_RETRIES: u32 = 4;

impl Fc {
    /// Waits until `pred` holds for the telemetry, at most `timeout_s` of the link's clock.
    pub async fn wait_until(
        &self,
        step: Step,
        timeout_s: f64,
        pred: impl Fn(&Telemetry) -> bool,
    ) -> Result<Telemetry, FlightError> {
        let mut rx = self.subscribe();
        let deadline = self.clock().now_ns() + secs_to_ns(timeout_s);
        loop {
            {
                let t = rx.borrow_and_update();
                if pred(&t) {
                    return Ok(t.clone());
                }
            }
            tokio::select! {
                biased;
                changed = rx.changed() => changed.map_err(|_| LinkError::Closed)?,
                () = self.clock().sleep_until(deadline) => {
                    let t = rx.borrow();
                    return if pred(&t) { Ok(t.clone()) } else { Err(FlightError::Timeout { step, timeout_s }) };
                }
            }
        }
    }

    async fn expect(&self, step: Step, command: MavCmd, params: [f32; 7]) -> Result<(), FlightError> {
        match self.command(command, params).await? {
            CommandOutcome::Accepted => Ok(()),
            outcome => Err(FlightError::Refused { step, outcome, reason: self.telemetry().status_text }),
        }
    }

    /// Asks for `mode` (retrying while PX4 says "temporarily rejected") and waits until the heartbeat
    /// shows it.
    pub async fn set_mode(&self, mode: Px4Mode) -> Result<(), FlightError> {
        let mut attempt = 0;
        loop {
            let (p1, p2, p3) = mode.set_mode_params(self.telemetry().armed);
            let nan = f32::NAN;
            match self.command(MavCmd::MAV_CMD_DO_SET_MODE, [p1, p2, p3, nan, nan, nan, nan]).await? {
                CommandOutcome::Accepted => break,
                outcome if outcome.is_retryable() && attempt < MODE_RETRIES => {
                    attempt += 1;
                    self.clock().sleep(NS_PER_S / 2).await;
                }
                outcome => {
                    return Err(FlightError::Refused {
                        step: Step::SetMode(mode),
                        outcome,
                        reason: self.telemetry().status_text,
                    });
                }
            }
        }
        // PX4 degrades AUTO.LAND to DESCEND when it has no position; that is the landing asked for.
        let shown =
            |t: &Telemetry| t.mode == Some(mode) || mode == Px4Mode::Land && t.mode == Some(Px4Mode::Descend);
        self.wait_until(Step::VerifyMode(mode), 2.0, shown).await.map(|_| ())
    }

    /// Streams `hold` for PX4's proof of life, then switches to OFFBOARD and verifies it. The stream
    /// keeps running afterwards (the caller replaces the setpoint; PX4 fails safe if it stops).
    pub async fn start_offboard(&self, hold: Setpoint) -> Result<(), FlightError> {
        self.set_setpoint(Some(hold)).await?;
        self.clock().sleep(STREAM_BEFORE_SWITCH_NS).await;
        self.set_mode(Px4Mode::Offboard).await
    }

    /// Arms (checks run on PX4: arming can be refused with a reason).
    pub async fn arm(&self) -> Result<(), FlightError> {
        self.expect(Step::Arm, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, params2(1.0, f32::NAN)).await?;
        self.wait_until(Step::Arm, 2.0, |t| t.armed).await.map(|_| ())
    }

    /// Disarms on the ground (never the forced 21196 kill).
    pub async fn disarm(&self) -> Result<(), FlightError> {
        self.expect(Step::Disarm, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, params2(0.0, f32::NAN)).await?;
        self.wait_until(Step::Disarm, 2.0, |t| !t.armed).await.map(|_| ())
    }

    /// Takes off through offboard to `altitude_m` above the current position and holds there, the
    /// way that works indoors: stream a hold point on the ground, switch to OFFBOARD, arm, then raise
    /// the setpoint. Returns the hold setpoint.
    pub async fn takeoff(&self, altitude_m: f64, timeout_s: f64) -> Result<Setpoint, FlightError> {
        let t = self.wait_until(Step::Connect, 10.0, |t| t.connected).await?;
        let t = if t.position.is_some() {
            t
        } else {
            self.wait_until(Step::Position, 5.0, |t| t.position.is_some()).await?
        };
        let (ground, _) = t.position.unwrap_or_default();
        let yaw = t.attitude.map_or(0.0, |(q, _)| q.euler_angles().2);
        let now = self.clock().now_ns();
        self.start_offboard(hold_setpoint(ground, yaw, now)).await?;
        self.arm().await?;
        let target = ground + Vector3::new(0.0, 0.0, altitude_m);
        let hold = hold_setpoint(target, yaw, self.clock().now_ns());
        self.set_setpoint(Some(hold.clone())).await?;
        self.wait_until(Step::Climb, timeout_s, |t| {
            t.position.is_some_and(|(p, _)| (p.z - target.z).abs() < 0.1)
        })
        .await?;
        Ok(hold)
    }

    /// Takes off with PX4's own AUTO.TAKEOFF to `altitude_m` (MIS_TAKEOFF_ALT), which ends in Hold:
    /// where PX4 has a global position (outdoors, or indoors with an origin set). Indoors without one,
    /// use [`Fc::takeoff`].
    pub async fn takeoff_auto(&self, altitude_m: f64, timeout_s: f64) -> Result<(), FlightError> {
        let t = self.wait_until(Step::Connect, 10.0, |t| t.connected && t.position.is_some()).await?;
        let ground_z = t.position.map_or(0.0, |(p, _)| p.z);
        match self.set_param("MIS_TAKEOFF_ALT", crate::params::ParamValue::Float(altitude_m as f32)).await? {
            CommandOutcome::Accepted => {}
            outcome => {
                return Err(FlightError::Refused {
                    step: Step::Param,
                    outcome,
                    reason: self.telemetry().status_text,
                });
            }
        }
        self.arm().await?;
        self.expect(Step::SetMode(Px4Mode::Takeoff), MavCmd::MAV_CMD_NAV_TAKEOFF, [f32::NAN; 7]).await?;
        self.wait_until(Step::Climb, timeout_s, |t| {
            t.mode == Some(Px4Mode::Hold)
                && t.position.is_some_and(|(p, _)| (p.z - ground_z - altitude_m).abs() < 0.2)
        })
        .await
        .map(|_| ())
    }

    /// Lands where the vehicle is (AUTO.LAND) and waits until PX4 has disarmed after touchdown.
    pub async fn land(&self, timeout_s: f64) -> Result<(), FlightError> {
        self.set_mode(Px4Mode::Land).await?;
        self.set_setpoint(None).await?;
        self.wait_until(Step::Touchdown, timeout_s, |t| !t.armed && t.landed_state == LandedState::OnGround)
            .await
            .map(|_| ())
    }

    /// Holds the current position: AUTO.LOITER where PX4 can (a global position), otherwise an offboard
    /// hold at the current position (indoors).
    pub async fn hold(&self) -> Result<Hold, FlightError> {
        let t = self.telemetry();
        let here = t.position.map(|(p, _)| {
            hold_setpoint(p, t.attitude.map_or(0.0, |(q, _)| q.euler_angles().2), self.clock().now_ns())
        });
        // In offboard, hold at once by streaming the current position: whatever PX4 says about
        // AUTO.LOITER next, the vehicle is not flying the old setpoint meanwhile.
        if t.mode == Some(Px4Mode::Offboard)
            && let Some(hold) = &here
        {
            self.set_setpoint(Some(hold.clone())).await?;
        }
        // One try at AUTO.LOITER, without retrying a refusal: indoors without a global position PX4
        // refuses it every time.
        let (p1, p2, p3) = Px4Mode::Hold.set_mode_params(t.armed);
        let nan = f32::NAN;
        if self.command(MavCmd::MAV_CMD_DO_SET_MODE, [p1, p2, p3, nan, nan, nan, nan]).await?
            == CommandOutcome::Accepted
        {
            self.wait_until(Step::VerifyMode(Px4Mode::Hold), 2.0, |t| t.mode == Some(Px4Mode::Hold)).await?;
            self.set_setpoint(None).await?;
            return Ok(Hold::Px4);
        }
        let hold = here.ok_or(FlightError::Timeout { step: Step::Position, timeout_s: 0.0 })?;
        if self.telemetry().mode != Some(Px4Mode::Offboard) {
            self.start_offboard(hold).await?;
        }
        Ok(Hold::Offboard)
    }
}
