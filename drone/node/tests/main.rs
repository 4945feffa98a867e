//! The onboard process's nodes against the simulator over real UDP and real Zenoh sessions.
#![allow(clippy::unwrap_used)]

mod detection;
mod mapping;
mod planner;
mod safety;
