//! The paper's two scenarios in the lockstep host (`uav_e2e::lockstep`): simulator, drone nodes
//! and ground observer in one process on simulated time. They succeed under the process tests'
//! checks, and two arena runs with the same seed give the same `mission.json`.

use uav_e2e::lockstep::{LockstepMission, fly};

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");

/// The shipped `world` and `mission` files (in config/), their paths, and the mission with seed 1.
fn mission(world: &str, mission: &str, limit_s: f64) -> (String, String, LockstepMission) {
    let world_file = format!("{ROOT}/config/worlds/{world}");
    let mission_file = format!("{ROOT}/config/missions/{mission}");
    let m = LockstepMission {
        world: uav_autonomy::world::World::load(std::path::Path::new(&world_file)).unwrap(),
        mission: std::fs::read_to_string(&mission_file).unwrap(),
        seed: 1,
        faults: None,
        limit_s,
    };
    (world_file, mission_file, m)
}

#[test]
fn the_arena_mission_in_lockstep_succeeds_and_repeats_exactly() {
    let (world_file, mission_file, m) = mission("arena_5x5.json", "arena.toml", 900.0);
    let first = fly(&m).unwrap();
    println!("lockstep: {:.1} s simulated in {:.1} s", first.sim_s, first.wall_s);
    assert!(first.result.failures().is_empty(), "{:?}", first.result.failures());
    let json = serde_json::to_value(&first.result).unwrap();
    crate::processes::check_inspections(&json, &world_file, &mission_file);
    let second = fly(&m).unwrap();
    assert_eq!(
        serde_json::to_string(&first.result).unwrap(),
        serde_json::to_string(&second.result).unwrap(),
        "the same seed, the same mission"
    );
}

#[test]
fn the_plant_mission_in_lockstep_explores_every_point_and_inspects_all_three_markers() {
    let (world_file, mission_file, m) = mission("plant_20x10.json", "explore_inspect.toml", 1500.0);
    let run = fly(&m).unwrap();
    println!("lockstep: {:.1} s simulated in {:.1} s", run.sim_s, run.wall_s);
    assert!(run.result.failures().is_empty(), "{:?}", run.result.failures());
    assert_eq!(run.result.exploration_points_reached, 10);
    let json = serde_json::to_value(&run.result).unwrap();
    crate::processes::check_inspections(&json, &world_file, &mission_file);
}
