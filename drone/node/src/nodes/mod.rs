//! The onboard nodes.

pub mod detection;
pub mod fc;
pub mod frames;
pub mod health;
pub mod mapping;
pub mod mission;
pub mod navigator;
pub mod ros2;
pub mod seen_ahead;
