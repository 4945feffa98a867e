//! uav-sim against its real clients over real UDP: uav-fc's PX4 client flies the simulated vehicle.
#![allow(clippy::unwrap_used)]

mod cameras;
mod flight;
mod stepped;
