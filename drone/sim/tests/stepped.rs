//! The deterministic mode: the same seed flies the same flight, bit for bit, without sleeping.

use mavlink::dialects::common::MavCmd;
use nalgebra::Vector3;
use uav_fc::client::{ClientConfig, CommandOutcome};
use uav_fc::flight::hold_setpoint;
use uav_fc::modes::Px4Mode;
use uav_protocol::clock::Stopwatch;
use uav_sim::px4::Profile;
use uav_sim::stepped::SteppedFlight;

/// Streams a hold point, switches to offboard, arms, climbs to 1.5 m and hovers; returns the true
/// position after every step.
fn flight(seed: u64) -> Vec<Vector3<f64>> {
    let mut config = super::flight::config(Profile::Gps);
    config.seed = seed;
    let mut ls = SteppedFlight::new(super::flight::arena(), &config, ClientConfig::default()).unwrap();
    let mut track = Vec::new();
    ls.run_for(0.5, |_| {});
    let ground = ls.client.telemetry().position.unwrap().0;
    let now = ls.now_ns();
    ls.client.set_setpoint(Some(&hold_setpoint(ground, 0.0, now)), now);
    ls.run_for(1.2, |_| {});
    let (p1, p2, p3) = Px4Mode::Offboard.set_mode_params(false);
    let nan = f32::NAN;
    let mode = ls.client.command(MavCmd::MAV_CMD_DO_SET_MODE, [p1, p2, p3, nan, nan, nan, nan]);
    let arm = ls.client.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, uav_fc::client::params2(1.0, nan));
    let mut outcomes = Vec::new();
    ls.run_for(1.0, |ls| outcomes.extend(ls.client.take_outcomes()));
    assert!(outcomes.contains(&(mode, CommandOutcome::Accepted)), "{outcomes:?}");
    assert!(outcomes.contains(&(arm, CommandOutcome::Accepted)), "{outcomes:?}");
    let now = ls.now_ns();
    ls.client.set_setpoint(Some(&hold_setpoint(ground + Vector3::new(0.0, 0.0, 1.5), 0.0, now)), now);
    ls.run_for(8.0, |ls| track.push(ls.sim.crafts[0].vehicle.state.position));
    track
}

#[test]
fn the_same_seed_flies_the_same_flight() {
    let wall = Stopwatch::start();
    let a = flight(7);
    let elapsed_s = wall.elapsed().as_secs_f64();
    let b = flight(7);
    assert_eq!(a, b, "identical, step by step");
    assert_ne!(a, flight(8), "the seed drives the noise");
    let last = a.last().unwrap();
    assert!((last.z - 1.5).abs() < 0.1, "climbed and holds: {last:?}");
    // 10.7 s of flight; reported, not asserted (timing is not a test).
    eprintln!("stepped: 10.7 simulated seconds in {elapsed_s:.2} s of wall time");
}

#[test]
fn vehicles_spawned_too_close_collide_with_each_other() {
    let mut config = super::flight::config(Profile::Gps);
    config.vehicles = 3;
    // Vehicles 0 and 1 half a metre apart (less than two radii), vehicle 2 well away.
    config.spawns = vec![[2.0, 1.0], [2.5, 1.0], [3.5, 3.5]];
    let mut sim = uav_sim::Simulation::in_memory(super::flight::arena(), &config).unwrap();
    let contacts = sim.step();
    let mut met: Vec<(u8, String)> = contacts.into_iter().map(|(i, c)| (i, c.obstacle)).collect();
    met.sort();
    assert_eq!(met, vec![(0, "uav/2".to_string()), (1, "uav/1".to_string())]);
    assert!(sim.step().is_empty(), "a contact is reported once, when it starts");
    assert_eq!(sim.crafts[2].collisions, 0);
}
