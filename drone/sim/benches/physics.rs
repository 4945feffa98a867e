//! Physics throughput: simulated steps per second on one core. A mission at 20x real time needs
//! 250 Hz x 20 = 5,000 steps/s per vehicle.
#![allow(missing_docs)] // criterion macros make undocumented items.

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use std::hint::black_box;
use uav_autonomy::world::World;
use uav_protocol::config::{load_validated, source_config_dir};
use uav_sim::Simulation;
use uav_sim::config::RawSimConfig;
use uav_sim::vehicle::{Estimate, Target, Vehicle, VehicleParams};

fn plant() -> World {
    World::load(&source_config_dir().expect("config dir").join("worlds/plant_20x10.json"))
        .expect("plant world")
}

fn physics(c: &mut Criterion) {
    // The controller and dynamics of one flying vehicle.
    let mut v = Vehicle::new(VehicleParams::default(), Vector3::new(1.0, 1.0, 1.5), 0.0);
    let target = Target::hold(Vector3::new(5.0, 3.0, 1.5), 1.0);
    c.bench_function("vehicle_step_flying", |b| {
        b.iter(|| {
            let s = v.state;
            let est = Estimate { position: s.position, velocity: s.velocity, attitude: s.attitude };
            v.step(0.004, Some(black_box(&target)), &est, &Vector3::zeros());
        });
    });
    // A whole simulation step: MAVLink poll, autopilot, physics, estimator, collision checks against
    // the plant's boxes, and the due telemetry built (no client: nothing is sent).
    let mut config = load_validated::<RawSimConfig>(None).expect("defaults");
    config.mavlink.onboard_local_port = 0;
    config.mavlink.onboard_remote_port = 0;
    config.mavlink.gcs_link = false;
    let mut sim = Simulation::new(plant(), &config).expect("simulation");
    c.bench_function("simulation_step_plant", |b| b.iter(|| black_box(sim.step())));
}

criterion_group!(benches, physics);
criterion_main!(benches);
