//! PX4's flight modes as they appear on MAVLink: `custom_mode = main << 16 | sub << 24`
//! (`px4_custom_mode.h`), the HEARTBEAT `base_mode` flags per mode (`HEARTBEAT.hpp` with the control
//! flags of `control_mode.cpp`), and the DO_SET_MODE parameters. The simulator produces these bytes and
//! the client decodes them, from this one table.

use uav_protocol::msg::FlightMode;

/// `MAV_MODE_FLAG_CUSTOM_MODE_ENABLED`.
pub const FLAG_CUSTOM: u8 = 1;
/// `MAV_MODE_FLAG_AUTO_ENABLED`.
pub const FLAG_AUTO: u8 = 4;
/// `MAV_MODE_FLAG_GUIDED_ENABLED`.
pub const FLAG_GUIDED: u8 = 8;
/// `MAV_MODE_FLAG_STABILIZE_ENABLED`.
pub const FLAG_STABILIZE: u8 = 16;
/// `MAV_MODE_FLAG_MANUAL_INPUT_ENABLED`.
pub const FLAG_MANUAL: u8 = 64;
/// `MAV_MODE_FLAG_SAFETY_ARMED`.
pub const FLAG_ARMED: u8 = 128;

/// A PX4 navigation state a multicopter can be in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[allow(missing_docs)]
pub enum Px4Mode {
    Manual,
    Altctl,
    Posctl,
    AutoReady,
    Takeoff,
    Hold,
    Mission,
    Rtl,
    Land,
    Precland,
    Descend,
    Acro,
    Offboard,
    Stabilized,
    Termination,
}

/// Every mode, for tables and tests.
pub const ALL_MODES: [Px4Mode; 15] = [
    Px4Mode::Manual,
    Px4Mode::Altctl,
    Px4Mode::Posctl,
    Px4Mode::AutoReady,
    Px4Mode::Takeoff,
    Px4Mode::Hold,
    Px4Mode::Mission,
    Px4Mode::Rtl,
    Px4Mode::Land,
    Px4Mode::Precland,
    Px4Mode::Descend,
    Px4Mode::Acro,
    Px4Mode::Offboard,
    Px4Mode::Stabilized,
    Px4Mode::Termination,
];

impl Px4Mode {
    /// `(main_mode, sub_mode)` as in `px4_custom_mode.h`.
    pub fn main_sub(self) -> (u8, u8) {
        match self {
            Self::Manual => (1, 0),
            Self::Altctl => (2, 0),
            Self::Posctl => (3, 0),
            Self::AutoReady => (4, 1),
            Self::Takeoff => (4, 2),
            Self::Hold => (4, 3),
            Self::Mission => (4, 4),
            Self::Rtl => (4, 5),
            Self::Land => (4, 6),
            Self::Precland => (4, 9),
            Self::Descend => (4, 20),
            Self::Acro => (5, 0),
            Self::Offboard => (6, 0),
            Self::Stabilized => (7, 0),
            Self::Termination => (10, 0),
        }
    }

    /// HEARTBEAT `custom_mode`.
    pub fn custom_mode(self) -> u32 {
        let (main, sub) = self.main_sub();
        u32::from(main) << 16 | u32::from(sub) << 24
    }

    /// Decodes a HEARTBEAT `custom_mode`; `None` for modes this table does not know (external modes,
    /// follow-target, VTOL takeoff).
    pub fn from_custom_mode(custom_mode: u32) -> Option<Self> {
        let main = ((custom_mode >> 16) & 0xff) as u8;
        let sub = ((custom_mode >> 24) & 0xff) as u8;
        Self::from_main_sub(main, if main == 4 { sub } else { 0 })
    }

    /// The mode DO_SET_MODE's `(param2, param3)` asks for, with PX4's rule that AUTO with sub-mode 0
    /// means MISSION. `None` for an unsupported combination (PX4 rejects it).
    pub fn from_main_sub(main: u8, sub: u8) -> Option<Self> {
        if main == 4 && sub == 0 {
            return Some(Self::Mission);
        }
        ALL_MODES.into_iter().find(|m| {
            let (mm, ms) = m.main_sub();
            // Outside AUTO the sub-mode only selects variants (orbit, slow) of the same main mode.
            mm == main && (main != 4 || ms == sub)
        })
    }

    /// HEARTBEAT `base_mode` for this mode, as PX4 fills it for a multicopter.
    pub fn base_mode(self, armed: bool) -> u8 {
        let control = match self {
            Self::Manual | Self::Altctl | Self::Posctl | Self::Stabilized => FLAG_MANUAL | FLAG_STABILIZE,
            Self::Acro => FLAG_MANUAL,
            Self::AutoReady
            | Self::Takeoff
            | Self::Hold
            | Self::Mission
            | Self::Rtl
            | Self::Land
            | Self::Precland
            | Self::Descend => FLAG_AUTO | FLAG_GUIDED | FLAG_STABILIZE,
            // Offboard position/velocity/acceleration control sets the attitude flag only.
            Self::Offboard => FLAG_STABILIZE,
            Self::Termination => 0,
        };
        FLAG_CUSTOM | control | if armed { FLAG_ARMED } else { 0 }
    }

    /// DO_SET_MODE `(param1, param2, param3)` for this mode, as MAVSDK sends them.
    pub fn set_mode_params(self, armed: bool) -> (f32, f32, f32) {
        let (main, sub) = self.main_sub();
        (f32::from(FLAG_CUSTOM | if armed { FLAG_ARMED } else { 0 }), f32::from(main), f32::from(sub))
    }

    /// PX4's display name (as QGroundControl shows it).
    pub fn name(self) -> &'static str {
        match self {
            Self::Manual => "MANUAL",
            Self::Altctl => "ALTCTL",
            Self::Posctl => "POSCTL",
            Self::AutoReady => "AUTO.READY",
            Self::Takeoff => "AUTO.TAKEOFF",
            Self::Hold => "AUTO.LOITER",
            Self::Mission => "AUTO.MISSION",
            Self::Rtl => "AUTO.RTL",
            Self::Land => "AUTO.LAND",
            Self::Precland => "AUTO.PRECLAND",
            Self::Descend => "DESCEND",
            Self::Acro => "ACRO",
            Self::Offboard => "OFFBOARD",
            Self::Stabilized => "STABILIZED",
            Self::Termination => "TERMINATION",
        }
    }

    /// The mode on our wire (`FcState.mode`).
    pub fn flight_mode(self) -> FlightMode {
        match self {
            Self::Manual => FlightMode::Manual,
            Self::Altctl => FlightMode::Altctl,
            Self::Posctl => FlightMode::Posctl,
            Self::AutoReady | Self::Hold => FlightMode::Hold,
            Self::Takeoff => FlightMode::Takeoff,
            Self::Mission => FlightMode::Mission,
            Self::Rtl => FlightMode::Rtl,
            Self::Land | Self::Precland => FlightMode::Land,
            Self::Descend => FlightMode::Descend,
            Self::Acro => FlightMode::Acro,
            Self::Offboard => FlightMode::Offboard,
            Self::Stabilized => FlightMode::Stabilized,
            Self::Termination => FlightMode::Termination,
        }
    }
}

impl std::fmt::Display for Px4Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The table of `px4-mavlink.md` section 1.2: mode, custom_mode, base_mode disarmed / armed.
    const REFERENCE: [(Px4Mode, u32, u8, u8); 15] = [
        (Px4Mode::Manual, 65536, 81, 209),
        (Px4Mode::Altctl, 131_072, 81, 209),
        (Px4Mode::Posctl, 196_608, 81, 209),
        (Px4Mode::AutoReady, 17_039_360, 29, 157),
        (Px4Mode::Takeoff, 33_816_576, 29, 157),
        (Px4Mode::Hold, 50_593_792, 29, 157),
        (Px4Mode::Mission, 67_371_008, 29, 157),
        (Px4Mode::Rtl, 84_148_224, 29, 157),
        (Px4Mode::Land, 100_925_440, 29, 157),
        (Px4Mode::Precland, 151_257_088, 29, 157),
        (Px4Mode::Acro, 327_680, 65, 193),
        (Px4Mode::Offboard, 393_216, 17, 145),
        (Px4Mode::Stabilized, 458_752, 81, 209),
        (Px4Mode::Termination, 655_360, 1, 129),
        (Px4Mode::Descend, 335_806_464, 29, 157),
    ];

    #[test]
    fn matches_the_reference_table() {
        for (mode, custom, disarmed, armed) in REFERENCE {
            assert_eq!(mode.custom_mode(), custom, "{mode}");
            assert_eq!(mode.base_mode(false), disarmed, "{mode}");
            assert_eq!(mode.base_mode(true), armed, "{mode}");
            assert_eq!(Px4Mode::from_custom_mode(custom), Some(mode), "{mode}");
        }
    }

    #[test]
    fn set_mode_parameters_follow_px4_rules() {
        assert_eq!(Px4Mode::Offboard.set_mode_params(false), (1.0, 6.0, 0.0));
        assert_eq!(Px4Mode::Hold.set_mode_params(true), (129.0, 4.0, 3.0));
        assert_eq!(Px4Mode::from_main_sub(4, 0), Some(Px4Mode::Mission));
        assert_eq!(Px4Mode::from_main_sub(3, 1), Some(Px4Mode::Posctl), "orbit is a POSCTL variant");
        assert_eq!(Px4Mode::from_main_sub(4, 17), None, "external modes are not ours");
        assert_eq!(Px4Mode::from_main_sub(9, 0), None);
        assert_eq!(Px4Mode::from_custom_mode(0), None);
    }
}
