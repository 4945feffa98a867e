//! End-to-end tests that start the simulator, the drone and the ground station together, as real
//! processes over Zenoh on loopback or in the deterministic lockstep host, and assert on the
//! simulator's ground truth.

pub mod bench_args;
pub mod blind;
pub mod campaign;
pub mod heading;
pub mod hostile;
pub mod inspection;
pub mod lockstep;
pub mod operator;
pub mod plant_scans;
pub mod schemas;
pub mod trace;
