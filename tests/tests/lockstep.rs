//! The paper's two scenarios in the lockstep host (`uav_e2e::lockstep`): simulator, drone nodes
//! and ground observer in one process on simulated time. They succeed under the process tests'
//! checks, and two arena runs with the same seed give the same `mission.json`; the arena's faults
//! (an estimate freeze, an obstacle appearing, the ground station leaving) end as designed.

use uav_drone::config_mission::{GroundLost, MissionConfig};
use uav_e2e::lockstep::{GroundAway, LockstepMission, LockstepRun};
use uav_protocol::config::load_validated;
use uav_sim::faults::RawFaults;

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");

/// Flies `m` in lockstep, beside other lockstep runs but not beside a demo of processes.
fn fly(m: &LockstepMission) -> anyhow::Result<LockstepRun> {
    let _shared = crate::processes::beside_lockstep_runs();
    uav_e2e::lockstep::fly(m)
}

/// The shipped `world` and `mission` files (in config/), their paths, and the mission with seed 1.
fn mission(world: &str, mission: &str, limit_s: f64) -> (String, String, LockstepMission) {
    let world_file = format!("{ROOT}/config/worlds/{world}");
    let mission_file = format!("{ROOT}/config/missions/{mission}");
    let m = LockstepMission::new(
        uav_autonomy::world::World::load(std::path::Path::new(&world_file)).unwrap(),
        std::fs::read_to_string(&mission_file).unwrap(),
        1,
        limit_s,
    );
    (world_file, mission_file, m)
}

/// The arena mission with the fault schedule `faults` (a file in config/faults/).
fn arena_with_faults(faults: &str) -> (String, String, LockstepMission) {
    let (world_file, mission_file, mut m) = mission("arena_5x5.json", "arena.toml", 900.0);
    let path = format!("{ROOT}/config/faults/{faults}");
    m.faults = Some(load_validated::<RawFaults>(Some(std::path::Path::new(&path))).unwrap());
    (world_file, mission_file, m)
}

/// The arena mission with the ground station away from `from_s` (until `back_s`) and the
/// drone's `[mission] ground_lost` set to `action`, after a one-second grace.
fn arena_with_the_ground_away(action: GroundLost, from_s: f64, back_s: Option<f64>) -> LockstepRun {
    let (_, _, mut m) = mission("arena_5x5.json", "arena.toml", 900.0);
    m.drone_mission = MissionConfig { ground_lost: action, ground_lost_after_s: 1.0 };
    m.ground_away = Some(GroundAway { from_s, back_s });
    let run = fly(&m).unwrap();
    println!("{action:?}: {:?}, hold {:?}", run.result.failures, run.away_hold);
    run
}

/// Issue 30's flight on the simulator's truth and the streams: in transit the heading is within
/// 15 deg of the direction of travel (all but 1% of the time moving, for gusts of the estimate),
/// and no voxel is flown into before the map has seen it.
fn flies_as_the_paper(run: &LockstepRun) {
    let h = run.heading;
    assert!(h.moving_s > 10.0, "it flew: {h:?}");
    assert!(h.off_15_s <= 0.01 * h.moving_s, "the heading was off the direction of travel: {h:?}");
    assert_eq!(run.blind.voxels, 0, "flew into unseen space: {:?}", run.blind);
    // The square in one trajectory: its corners captured in passing (the last as the drone comes
    // to rest there), each capture with the whole marker in view.
    let inspected = || run.result.markers.iter().filter(|m| m.status == "inspected");
    for m in inspected() {
        let speeds: Vec<String> = m
            .viewpoints
            .iter()
            .map(|v| format!("{} {:.3}", v.name, v.true_speed_m_s.unwrap_or(0.0)))
            .collect();
        println!("marker {}: m/s at the captures: {}", m.id, speeds.join(", "));
    }
    for m in inspected() {
        for v in &m.viewpoints {
            assert!(v.marker_in_view, "marker {}: not in view at {}", m.id, v.name);
            let speed = v.true_speed_m_s.unwrap_or(0.0);
            if ["TL", "TR", "BR"].contains(&v.name.as_str()) {
                assert!(
                    speed > CORNER_PASSING_M_S,
                    "marker {}: stopped at {} ({speed:.3} m/s)",
                    m.id,
                    v.name
                );
            }
        }
    }
}

/// Slower than this at a corner is a stop, m/s: hovering for a capture, the drone drifts at
/// 0.001-0.004 m/s; the square's first corner, entered from its centre with a 135 degree turn, is
/// passed at about 0.02 m/s.
const CORNER_PASSING_M_S: f64 = 0.01;

#[test]
fn the_arena_mission_in_lockstep_succeeds_and_repeats_exactly() {
    let (world_file, mission_file, m) = mission("arena_5x5.json", "arena.toml", 900.0);
    let first = fly(&m).unwrap();
    println!("lockstep: {:.1} s simulated in {:.1} s", first.sim_s, first.wall_s);
    println!("blind: {:?}\nheading: {:?}", first.blind, first.heading);
    assert!(first.result.failures.is_empty(), "{:?}", first.result.failures);
    flies_as_the_paper(&first);
    let json = serde_json::to_value(&first.result).unwrap();
    crate::processes::check_inspections(&json, &world_file, &mission_file);
    let written: serde_json::Value =
        serde_json::from_str(&uav_ground::json::to_string(&first.result).unwrap()).unwrap();
    let wrong = uav_e2e::schemas::violations("mission", &written);
    assert!(wrong.is_empty(), "mission.json against its schema: {wrong:#?}");
    assert_eq!(uav_ground::json::unitless_floats(&written), Vec::<String>::new());
    let second = fly(&m).unwrap();
    assert_eq!(
        serde_json::to_string(&first.result).unwrap(),
        serde_json::to_string(&second.result).unwrap(),
        "the same seed, the same mission"
    );
}

/// Farthest a held vehicle may move once it has settled, m (the position hold's own wander).
const HELD_STILL_M: f64 = 0.15;

/// The operator holds once in each phase of the arena mission and resumes: as the take-off starts
/// (the hold takes effect at its height), in transit, in the approach, in the square, and as a
/// capture is taken. Each hold is answered, shown as `Holding` throughout, stops the vehicle within
/// 10 s and keeps it still for 5 s, and resumes into the flight's own phase; the mission still
/// inspects everything.
#[test]
fn holds_and_resumes_in_every_phase_in_lockstep() {
    use uav_e2e::operator::CAPTURE;
    use uav_protocol::msg::MissionPhase;
    let (_, _, mut m) = mission("arena_5x5.json", "arena.toml", 900.0);
    let triggers = ["takeoff", "fly_to", "approach", "inspect_square", CAPTURE];
    m.hold_in = triggers.map(String::from).into();
    let run = fly(&m).unwrap();
    for h in &run.holds {
        let (stop_s, moved_m) = (h.stop_s, h.moved_m);
        println!(
            "{}: {:?}, shown {:?}, stopped in {stop_s:.1} s, moved {moved_m:.3} m",
            h.trigger, h.hold, h.shown
        );
    }
    let mut held: Vec<&str> = run.holds.iter().map(|h| h.trigger.as_str()).collect();
    held.sort_unstable();
    let mut all = triggers;
    all.sort_unstable();
    assert_eq!(held, all, "a hold in each");
    for h in &run.holds {
        assert!(h.hold.0, "{}: hold refused: {}", h.trigger, h.hold.1);
        assert_eq!(h.shown, [MissionPhase::Holding], "{}: the status while held", h.trigger);
        assert!(h.stop_s.is_finite(), "{}: did not stop", h.trigger);
        assert!(h.moved_m < HELD_STILL_M, "{}: moved {:.3} m while held", h.trigger, h.moved_m);
        let (accepted, reason, phase) = &h.resume;
        assert!(accepted, "{}: resume refused: {reason}", h.trigger);
        assert!(
            matches!(phase, MissionPhase::Exploring | MissionPhase::Inspecting),
            "{}: resumed into {phase:?}",
            h.trigger
        );
    }
    assert!(run.result.failures.is_empty(), "{:?}", run.result.failures);
}

/// Issue 27's attack on the nodes: from 20 s of the arena mission on, a hostile peer puts malformed
/// samples on every key of the drone's table and malformed or bare requests to every service, once
/// a simulated second. Every node logs, refuses and goes on: the mission inspects everything as it
/// does undisturbed (it froze the mission node for good before).
#[test]
fn malformed_input_on_every_key_and_service_leaves_the_mission_flying_in_lockstep() {
    let (world_file, mission_file, mut m) = mission("arena_5x5.json", "arena.toml", 900.0);
    m.hostile_from_s = Some(20.0);
    let before = uav_protocol::bus::malformed_inputs();
    let run = fly(&m).unwrap();
    let sent = run.hostile;
    // Counted as health reports it (this process's nodes, the drone's and the observers' alike).
    let counted = uav_protocol::bus::malformed_inputs() - before;
    println!(
        "lockstep: {:.1} s simulated in {:.1} s; hostile: {sent:?}; counted {counted}",
        run.sim_s, run.wall_s
    );
    assert!(run.result.failures.is_empty(), "{:?}", run.result.failures);
    let json = serde_json::to_value(&run.result).unwrap();
    crate::processes::check_inspections(&json, &world_file, &mission_file);
    let rounds = (run.sim_s - 20.0).floor() as u64;
    assert!(sent.samples >= 100 * rounds && sent.requests >= 12 * rounds, "it pestered: {sent:?}");
    assert!(counted >= 10 * rounds, "malformed input counted: {counted}");
    // Every request but the snapshot's (which carries nothing to read) is refused or unanswered.
    assert!(sent.refused >= sent.requests - sent.requests / 5, "{sent:?}");
}

/// The paper's real experiment: its arena with 0.1 m markers, the side stated in the mission file
/// (never read from the world). Each marker is placed by the stated side, so its viewpoints fall
/// where the true marker puts them.
#[test]
fn the_paper_arena_with_its_stated_0_1_m_markers_in_lockstep_succeeds() {
    let (world_file, mission_file, m) = mission("arena_5x5_paper.json", "arena_paper.toml", 900.0);
    let run = fly(&m).unwrap();
    println!("lockstep: {:.1} s simulated in {:.1} s", run.sim_s, run.wall_s);
    assert!(run.result.failures.is_empty(), "{:?}", run.result.failures);
    flies_as_the_paper(&run);
    for marker in &run.result.markers {
        assert_eq!(marker.side_m, Some(0.1), "marker {} placed by the stated side", marker.id);
    }
    let json = serde_json::to_value(&run.result).unwrap();
    crate::processes::check_inspections(&json, &world_file, &mission_file);
}

#[test]
fn the_plant_mission_in_lockstep_explores_every_point_and_inspects_all_three_markers() {
    let (world_file, mission_file, m) = mission("plant_20x10.json", "explore_inspect.toml", 1500.0);
    let run = fly(&m).unwrap();
    println!("lockstep: {:.1} s simulated in {:.1} s", run.sim_s, run.wall_s);
    println!("blind: {:?}\nheading: {:?}", run.blind, run.heading);
    assert!(run.result.failures.is_empty(), "{:?}", run.result.failures);
    assert_eq!(run.result.exploration_points_reached, 10);
    flies_as_the_paper(&run);
    let json = serde_json::to_value(&run.result).unwrap();
    crate::processes::check_inspections(&json, &world_file, &mission_file);
}

#[test]
fn an_estimate_freeze_in_lockstep_hands_the_drone_to_the_safety_action() {
    let (_, _, m) = arena_with_faults("arena_estimate_freeze.toml");
    let r = fly(&m).unwrap().result;
    assert_eq!(r.phase, "Aborted", "{:?}", r.failures);
    assert!(r.last_error.contains("pose stale") && r.last_error.contains("took over"), "{}", r.last_error);
    assert_eq!(r.collisions, 0);
}

#[test]
fn an_obstacle_appearing_in_lockstep_is_flown_around() {
    let (world_file, mission_file, m) = arena_with_faults("arena_obstacle.toml");
    let r = fly(&m).unwrap().result;
    assert!(r.failures.is_empty(), "{:?}", r.failures);
    crate::processes::check_inspections(&serde_json::to_value(&r).unwrap(), &world_file, &mission_file);
}

/// The ground leaves 60 s into the simulation: the drone is exploring then (takeoff at about 5 s).
const GROUND_LEAVES_S: f64 = 60.0;

#[test]
fn with_the_ground_gone_in_lockstep_the_mission_goes_on() {
    let r = arena_with_the_ground_away(GroundLost::Continue, GROUND_LEAVES_S, None).result;
    assert!(r.failures.is_empty(), "{:?}", r.failures);
}

#[test]
fn with_the_ground_gone_and_ground_lost_land_in_lockstep_the_drone_lands() {
    let r = arena_with_the_ground_away(GroundLost::Land, GROUND_LEAVES_S, None).result;
    assert_eq!(r.phase, "Aborted", "{:?}", r.failures);
    assert!(r.last_error.contains("ground link lost: landed"), "{}", r.last_error);
    assert!(r.exploration_points_reached < r.exploration_points_total, "it ended early");
    assert_eq!(r.collisions, 0);
}

#[test]
fn with_ground_lost_hold_in_lockstep_the_drone_hovers_until_a_ground_station_is_back() {
    let away_s = 10.0;
    let run = arena_with_the_ground_away(GroundLost::Hold, GROUND_LEAVES_S, Some(GROUND_LEAVES_S + away_s));
    let (held_s, moved_m) = run.away_hold.expect("the mission held");
    // The hold starts after the one-second grace and the status's own period.
    assert!(held_s > away_s - 2.5, "it held while the ground was away: {held_s:.1} s");
    // From where the hold began, braking included: the operator's holds' bound (0.108 m measured
    // since the detection, mapping and planner nodes moved onto the node model; 0.1 m held before).
    assert!(moved_m < HELD_STILL_M, "in place: {moved_m:.3} m");
    let r = &run.result;
    assert!(r.failures.is_empty(), "then went on and finished: {:?}", r.failures);
    assert!(r.last_error.contains("held until a ground station came back"), "{}", r.last_error);
}

#[test]
fn when_the_depth_camera_stops_in_lockstep_the_drone_hovers_until_the_map_follows_again() {
    let (world_file, mission_file, m) = arena_with_faults("arena_depth_dropout.toml");
    let run = fly(&m).unwrap();
    println!("notes: {:?}", run.notes);
    let r = &run.result;
    assert!(r.failures.is_empty(), "{:?}", r.failures);
    crate::processes::check_inspections(&serde_json::to_value(r).unwrap(), &world_file, &mission_file);
    // A 20 s dropout: the map is stale 2 s after the last frame; the drone hovers for it once it
    // flies (a turn in place needs none), at least 4 s of the dropout.
    let waited: Vec<f64> = run
        .notes
        .iter()
        .filter_map(|n| n.strip_prefix("the map stopped following the drone: hovered "))
        .filter_map(|n| n.split(' ').next()?.parse().ok())
        .collect();
    assert!(waited.iter().any(|&s| s > 4.0), "it hovered for the map: {:?}", run.notes);
}
