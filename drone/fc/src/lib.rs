//! The MAVLink link to a PX4 flight controller: connection by URL, heartbeats, a command sender with
//! PX4's acknowledgement rules, the offboard session, telemetry into the world frame, and the one home
//! of every ENU/NED conversion (the simulator calls the same functions). It must fly a real PX4
//! unchanged; the simulator is its test partner.

pub mod client;
pub mod flight;
pub mod frames;
pub mod link;
pub mod modes;
pub mod params;
pub mod wire;
