//! The PX4 autopilot as the drone sees it over MAVLink: commander (modes, arming, mode requirements,
//! failsafes, auto-disarm), navigator (takeoff, hold, land, return), the offboard rules and the
//! parameter and command protocols. Sans-IO: MAVLink messages and time in, messages and a controller
//! target out; [`crate::net`] moves the bytes.
//!
//! Every rule cites the PX4 behaviour it copies in `../shared/reference/px4-mavlink.md`.

mod commands;
pub mod params;
pub mod signing;
pub mod streams;
mod telemetry;

use mavlink::dialects::common::{MavMessage, MavSeverity, STATUSTEXT_DATA};
use nalgebra::Vector3;
use uav_fc::modes::Px4Mode;
use uav_protocol::StampNs;
use uav_protocol::clock::{NS_PER_S, secs_to_ns};

use crate::battery::Battery;
use crate::vehicle::{Estimate, State, Target};
use params::Params;

/// Which sensors the autopilot has: PX4 SITL with GPS, or an indoor vehicle with only VIO.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Profile {
    /// Global position and home from boot (MAVSDK's examples pass).
    #[default]
    Gps,
    /// No global position, no home and no Hold until an origin is set.
    Vio,
}

impl std::str::FromStr for Profile {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "gps" => Ok(Self::Gps),
            "vio" => Ok(Self::Vio),
            other => Err(format!("unknown profile {other:?} (expected gps or vio)")),
        }
    }
}

/// What the autopilot reads from the simulated world each step.
#[derive(Debug, Clone, Copy)]
pub struct Sensors<'a> {
    /// Latest estimate.
    pub estimate: &'a Estimate,
    /// When it was produced.
    pub estimate_stamp_ns: StampNs,
    /// The truth (land detector, rates, thrust).
    pub truth: &'a State,
    /// Battery.
    pub battery: &'a Battery,
    /// Estimator reset counter.
    pub reset_counter: u8,
    /// Highest altitude a return may climb to, m.
    pub ceiling_m: f64,
}

impl<'a> Sensors<'a> {
    /// What the autopilot reads of a vehicle whose latest published estimate is `estimate` at
    /// `estimate_stamp_ns`.
    pub fn of(
        estimate: &'a Estimate,
        estimate_stamp_ns: StampNs,
        truth: &'a State,
        battery: &'a Battery,
        reset_counter: u8,
        ceiling_m: f64,
    ) -> Self {
        Self { estimate, estimate_stamp_ns, truth, battery, reset_counter, ceiling_m }
    }
}

/// A geodetic origin (the EKF's global origin).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeoOrigin {
    /// Latitude, degrees.
    pub lat_deg: f64,
    /// Longitude, degrees.
    pub lon_deg: f64,
    /// Altitude AMSL, m.
    pub alt_m: f64,
}

/// PX4 SITL's default home (Zurich).
pub const SITL_ORIGIN: GeoOrigin = GeoOrigin { lat_deg: 47.397_742, lon_deg: 8.545_594, alt_m: 488.0 };

/// Counters of what the autopilot ignored.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    /// Messages addressed to another system or component.
    pub not_for_us: u64,
    /// Messages this autopilot does not handle.
    pub unhandled: u64,
    /// Setpoints dropped (bad frame, bad mask).
    pub bad_setpoints: u64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum RtlPhase {
    Climb,
    Return,
    Land,
}

/// The autopilot.
#[derive(Debug)]
pub struct Px4 {
    sysid: u8,
    profile: Profile,
    /// Parameters (PARAM_* protocol).
    pub params: Params,
    mode: Px4Mode,
    armed: bool,
    failsafe: bool,
    offboard_last_ns: Option<StampNs>,
    offboard_target: Option<Target>,
    offboard_raw: Option<mavlink::dialects::common::SET_POSITION_TARGET_LOCAL_NED_DATA>,
    /// Target of the current auto mode (hold point, takeoff point, landing point, carrot).
    auto_target: Target,
    takeoff_alt_m: f64,
    rtl_phase: RtlPhase,
    origin: Option<GeoOrigin>,
    home: Option<Vector3<f64>>,
    landed_since_ns: Option<StampNs>,
    took_off: bool,
    external_vision: Option<(StampNs, Vector3<f64>)>,
    broadcast: Vec<MavMessage>,
    /// What was ignored.
    pub counters: Counters,
}

impl Px4 {
    /// An autopilot that boots disarmed, on the ground at the estimate's position.
    pub fn new(sysid: u8, profile: Profile, estimate: &Estimate) -> Self {
        let origin = (profile == Profile::Gps).then_some(SITL_ORIGIN);
        Self {
            sysid,
            profile,
            params: Params::with_sysid(sysid),
            mode: if profile == Profile::Gps { Px4Mode::Hold } else { Px4Mode::Posctl },
            armed: false,
            failsafe: false,
            offboard_last_ns: None,
            offboard_target: None,
            offboard_raw: None,
            auto_target: Target::hold(estimate.position, estimate.attitude.euler_angles().2),
            takeoff_alt_m: 0.0,
            rtl_phase: RtlPhase::Climb,
            origin,
            home: origin.map(|_| estimate.position),
            landed_since_ns: None,
            took_off: false,
            external_vision: None,
            broadcast: Vec::new(),
            counters: Counters::default(),
        }
    }

    /// Current mode.
    pub fn mode(&self) -> Px4Mode {
        self.mode
    }

    /// Motors armed.
    pub fn armed(&self) -> bool {
        self.armed
    }

    /// A failsafe action is active.
    pub fn failsafe(&self) -> bool {
        self.failsafe
    }

    /// MAVLink system id.
    pub fn sysid(&self) -> u8 {
        self.sysid
    }

    /// Messages for every link (STATUSTEXT), taken once.
    pub fn take_broadcast(&mut self) -> Vec<MavMessage> {
        std::mem::take(&mut self.broadcast)
    }

    /// The speed and acceleration limits PX4's parameters set for the position controller.
    pub fn apply_limits(&self, vehicle: &mut crate::vehicle::VehicleParams) {
        let p = &self.params;
        vehicle.max_speed_xy_m_s = p.f("MPC_XY_VEL_MAX");
        vehicle.max_speed_up_m_s = p.f("MPC_Z_VEL_MAX_UP");
        vehicle.max_speed_down_m_s = p.f("MPC_Z_VEL_MAX_DN");
        vehicle.max_acc_xy_m_s2 = p.f("MPC_ACC_HOR");
    }

    /// External vision position (ENU) if one arrived within the last 0.5 s.
    pub fn external_vision(&self, now_ns: StampNs) -> Option<Vector3<f64>> {
        self.external_vision.filter(|(t, _)| now_ns.saturating_sub(*t) < NS_PER_S / 2).map(|(_, p)| p)
    }

    /// A STATUSTEXT for every link. Texts are kept within one 50-byte frame, as PX4's own are.
    fn say(&mut self, severity: MavSeverity, text: &str) {
        tracing::info!("px4[{}]: {text}", self.sysid);
        let mut end = text.len().min(50);
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        let text = &text[..end];
        self.broadcast.push(MavMessage::STATUSTEXT(STATUSTEXT_DATA {
            severity,
            text: text.into(),
            id: 0,
            chunk_seq: 0,
        }));
    }

    // ---- mode requirements (ModeUtil/mode_requirements.cpp) ----

    /// The EKF has a local position: estimates keep arriving.
    fn local_position_valid(now_ns: StampNs, s: &Sensors) -> bool {
        now_ns.saturating_sub(s.estimate_stamp_ns) < NS_PER_S
    }

    fn global_position_valid(&self, now_ns: StampNs, s: &Sensors) -> bool {
        self.origin.is_some() && Self::local_position_valid(now_ns, s)
    }

    fn offboard_signal_ok(&self, now_ns: StampNs) -> bool {
        let loss_ns = secs_to_ns(self.params.f("COM_OF_LOSS_T").max(0.0));
        self.offboard_last_ns.is_some_and(|t| now_ns.saturating_sub(t) <= loss_ns)
    }

    /// Why `mode` cannot run now, if it cannot.
    fn cannot_run(&self, mode: Px4Mode, now_ns: StampNs, s: &Sensors) -> Option<&'static str> {
        let local = Self::local_position_valid(now_ns, s);
        match mode {
            Px4Mode::Offboard if !self.offboard_signal_ok(now_ns) => Some("no offboard signal"),
            Px4Mode::Offboard => {
                let wants_position =
                    self.offboard_target.is_some_and(|t| t.position.iter().any(|c| c.is_finite()));
                (wants_position && !local).then_some("no local position")
            }
            Px4Mode::Takeoff | Px4Mode::AutoReady if !local => Some("no local position"),
            Px4Mode::Hold | Px4Mode::Rtl | Px4Mode::Precland if !self.global_position_valid(now_ns, s) => {
                Some("no global position")
            }
            Px4Mode::Takeoff
            | Px4Mode::AutoReady
            | Px4Mode::Land
            | Px4Mode::Descend
            | Px4Mode::Termination
            | Px4Mode::Hold
            | Px4Mode::Precland => None,
            Px4Mode::Rtl => self.home.is_none().then_some("no home position"),
            Px4Mode::Mission => Some("no valid mission"),
            Px4Mode::Manual | Px4Mode::Altctl | Px4Mode::Posctl | Px4Mode::Stabilized | Px4Mode::Acro => {
                Some("no manual control")
            }
        }
    }

    /// Why arming is refused now, if it is (preflight checks plus `canArm` of the current mode).
    fn arming_blocker(&self, now_ns: StampNs, s: &Sensors) -> Option<String> {
        if !s.truth.on_ground {
            Some("vehicle not landed".to_string())
        } else if s.battery.remaining() < 0.15 {
            Some("low battery".to_string())
        } else {
            self.cannot_run(self.mode, now_ns, s).map(|why| format!("{}: {why}", self.mode))
        }
    }

    /// Switches mode; the target of an auto mode is taken from where the vehicle is now.
    fn enter(&mut self, mode: Px4Mode, s: &Sensors) {
        if mode != self.mode {
            tracing::debug!("px4[{}]: {} -> {mode}", self.sysid, self.mode);
        }
        self.mode = mode;
        let yaw = s.estimate.attitude.euler_angles().2;
        match mode {
            Px4Mode::Takeoff => {
                let mut t = Target::hold(s.estimate.position, yaw);
                // The climb starts from where the vehicle is; the setpoint ramps at MPC_TKO_SPEED.
                self.takeoff_alt_m = s.estimate.position.z + self.takeoff_height_m();
                t.position.z = s.estimate.position.z;
                self.auto_target = t;
            }
            Px4Mode::Rtl => {
                self.rtl_phase = RtlPhase::Climb;
                self.auto_target = Target::hold(s.estimate.position, yaw);
            }
            Px4Mode::Land | Px4Mode::Descend => {
                let mut t = Target::hold(s.estimate.position, yaw);
                t.position.z = f64::NAN;
                t.velocity.z = -self.params.f("MPC_LAND_SPEED");
                if mode == Px4Mode::Descend {
                    t.position.x = f64::NAN;
                    t.position.y = f64::NAN;
                }
                self.auto_target = t;
            }
            _ => self.auto_target = Target::hold(s.estimate.position, yaw),
        }
    }

    fn takeoff_height_m(&self) -> f64 {
        self.params.f("MIS_TAKEOFF_ALT").max(0.5)
    }

    /// Runs the failsafe chain for losing the offboard signal (failsafe.cpp): COM_OBL_RC_ACT; a
    /// manual fallback without manual control becomes NAV_RCL_ACT; then degrade by what can run,
    /// Hold -> Return -> Land -> Descend -> Terminate.
    fn offboard_lost(&mut self, now_ns: StampNs, s: &Sensors) {
        let mut action = match self.params.i("COM_OBL_RC_ACT") {
            3 => Px4Mode::Rtl,
            4 => Px4Mode::Land,
            5 => Px4Mode::Hold,
            6 => Px4Mode::Termination,
            7 => {
                self.say(MavSeverity::MAV_SEVERITY_CRITICAL, "Failsafe: no offboard, disarming");
                self.armed = false;
                self.failsafe = true;
                return;
            }
            // Position, Altitude, Stabilized: all need manual control, which we never have.
            _ => match self.params.i("NAV_RCL_ACT") {
                1 => Px4Mode::Hold,
                3 => Px4Mode::Land,
                5 => Px4Mode::Termination,
                6 => {
                    self.say(MavSeverity::MAV_SEVERITY_CRITICAL, "Failsafe: no offboard, disarming");
                    self.armed = false;
                    self.failsafe = true;
                    return;
                }
                _ => Px4Mode::Rtl,
            },
        };
        let chain = [Px4Mode::Hold, Px4Mode::Rtl, Px4Mode::Land, Px4Mode::Descend, Px4Mode::Termination];
        let start = chain.iter().position(|m| *m == action).unwrap_or(0);
        for candidate in &chain[start..] {
            action = *candidate;
            let blocked = if *candidate == Px4Mode::Land {
                (!Self::local_position_valid(now_ns, s)).then_some("no position")
            } else {
                self.cannot_run(*candidate, now_ns, s)
            };
            if blocked.is_none() {
                break;
            }
        }
        self.say(MavSeverity::MAV_SEVERITY_CRITICAL, &format!("Failsafe: no offboard signal, {action}"));
        self.failsafe = true;
        self.enter(action, s);
    }

    /// One control step: state machine, then the controller's target (`None` = motors off or idle).
    pub fn update(&mut self, now_ns: StampNs, dt_s: f64, s: &Sensors) -> Option<Target> {
        let landed = s.truth.on_ground;
        if !self.armed {
            self.landed_since_ns = None;
            return None;
        }
        if !landed {
            self.took_off = true;
        }
        self.landed_since_ns = if landed { Some(self.landed_since_ns.unwrap_or(now_ns)) } else { None };
        // Auto-disarm (COM_DISARM_PRFLT without takeoff, COM_DISARM_LAND after landing).
        if let Some(since) = self.landed_since_ns {
            let (limit_s, why) = if self.took_off {
                (self.params.f("COM_DISARM_LAND"), "Disarmed after landing")
            } else {
                (self.params.f("COM_DISARM_PRFLT"), "Disarmed: no takeoff")
            };
            let landed_for = now_ns.saturating_sub(since);
            let pending_takeoff = self.mode == Px4Mode::Takeoff
                || self.mode == Px4Mode::Offboard && self.offboard_wants_climb(s);
            if limit_s > 0.0 && landed_for >= secs_to_ns(limit_s) && !pending_takeoff {
                self.say(MavSeverity::MAV_SEVERITY_INFO, why);
                self.disarm();
                return None;
            }
        }
        if self.mode == Px4Mode::Offboard && !self.offboard_signal_ok(now_ns) {
            self.offboard_lost(now_ns, s);
        }
        match self.mode {
            Px4Mode::Offboard => self.offboard_target,
            Px4Mode::Takeoff => {
                let speed = self.params.f("MPC_TKO_SPEED");
                let t = &mut self.auto_target;
                t.position.z = (t.position.z + speed * dt_s).min(self.takeoff_alt_m);
                if (s.estimate.position.z - self.takeoff_alt_m).abs() < 0.1 {
                    self.say(MavSeverity::MAV_SEVERITY_INFO, "Takeoff detected, holding");
                    let next = if self.cannot_run(Px4Mode::Hold, now_ns, s).is_none() {
                        Px4Mode::Hold
                    } else {
                        // Indoors without an origin Hold cannot run: PX4's chain ends in Land.
                        self.failsafe = true;
                        Px4Mode::Land
                    };
                    self.enter(next, s);
                }
                Some(self.auto_target)
            }
            Px4Mode::Land | Px4Mode::Descend => {
                if landed {
                    None
                } else {
                    Some(self.auto_target)
                }
            }
            Px4Mode::Rtl => Some(self.rtl_step(dt_s, s)),
            Px4Mode::Termination => None,
            _ if landed => None,
            _ => Some(self.auto_target),
        }
    }

    fn offboard_wants_climb(&self, s: &Sensors) -> bool {
        self.offboard_target.is_some_and(|t| {
            t.position.z > s.estimate.position.z + 0.05 || t.velocity.z > 0.05 || t.acceleration.z > 0.05
        })
    }

    fn rtl_step(&mut self, dt_s: f64, s: &Sensors) -> Target {
        let home = self.home.unwrap_or(s.estimate.position);
        let return_alt =
            (home.z + self.params.f("RTL_RETURN_ALT")).min(s.ceiling_m).max(s.estimate.position.z);
        match self.rtl_phase {
            RtlPhase::Climb => {
                self.auto_target.position.z = return_alt;
                if (s.estimate.position.z - return_alt).abs() < 0.2 {
                    self.rtl_phase = RtlPhase::Return;
                }
            }
            RtlPhase::Return => {
                // A carrot moving toward home at MPC_XY_CRUISE.
                let t = &mut self.auto_target;
                let to_home = Vector3::new(home.x - t.position.x, home.y - t.position.y, 0.0);
                let step = self.params.f("MPC_XY_CRUISE") * dt_s;
                if to_home.norm() <= step {
                    t.position.x = home.x;
                    t.position.y = home.y;
                    if (s.estimate.position.xy() - home.xy()).norm() < 0.3 {
                        self.rtl_phase = RtlPhase::Land;
                        self.enter(Px4Mode::Land, s);
                        self.mode = Px4Mode::Rtl;
                    }
                } else {
                    t.position += to_home.normalize() * step;
                }
            }
            RtlPhase::Land => {}
        }
        self.auto_target
    }

    fn disarm(&mut self) {
        self.armed = false;
        self.took_off = false;
        self.landed_since_ns = None;
    }
}

#[cfg(test)]
mod tests;
