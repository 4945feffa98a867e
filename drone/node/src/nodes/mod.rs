//! The onboard nodes.

pub mod health;
