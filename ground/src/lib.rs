//! The ground station: mission control commands and live status of every drone, the MCAP recorder and
//! replay, the Rerun viewer bridge, the inspection report and the ground planner host, plus the
//! one-command demo that starts simulator, drone and ground together.

/// This software's version: the crate's and the commit it was built from (`build.rs`).
pub const SOFTWARE_VERSION: &str = env!("UAV_SOFTWARE_VERSION");

pub mod command;
pub mod config;
pub mod control;
pub mod demo;
pub mod edge;
pub mod findings;
pub mod foxglove;
pub mod foxglove_live;
pub mod json;
pub mod keys;
pub mod plan_host;
pub mod plot;
pub mod record;
pub mod replay;
pub mod report;
pub mod result;
pub mod status;
pub mod view;
pub mod watch;
