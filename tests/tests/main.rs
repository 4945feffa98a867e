//! End-to-end tests: the real binaries as separate processes, and every shipped configuration file.
#![allow(clippy::unwrap_used)] // Test code: a failed unwrap is a failed test.

mod access;
mod campaign;
mod configs;
mod ground_loss;
mod lockstep;
mod map_accuracy;
mod processes;
