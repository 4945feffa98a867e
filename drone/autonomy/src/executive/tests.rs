use nalgebra::Point3;

use super::*;

const MISSION: &str = include_str!("../../../../config/missions/explore_inspect.toml");

fn library() -> TaskLibrary {
    TaskLibrary::parse(MISSION, "explore_inspect.toml").unwrap()
}

fn ctx(x: f64, y: f64) -> Context {
    Context { position: Point3::new(x, y, 1.5), battery: 1.0, now_s: 0.0 }
}

fn points() -> Vec<Point3<f64>> {
    vec![Point3::new(0.0, 0.0, 1.5), Point3::new(10.0, 0.0, 1.5), Point3::new(3.0, 0.0, 1.5)]
}

/// Steps until a new behaviour starts, and returns it.
fn start(exec: &mut Executive, c: &Context) -> Assignment {
    match exec.step(c) {
        Decision::Start(a) => a,
        other => panic!("expected a start, got {other:?}"),
    }
}

fn target(id: u32, x: f64, y: f64) -> Item {
    Item { param: "DMG".into(), index: id, anchor: Point3::new(x, y, 1.5), priority: 0.0 }
}

#[test]
fn the_mission_file_parses_and_allocates_one_flyto_per_point() {
    let exec = Executive::new(library(), &points());
    let names: Vec<&str> = exec.nodes().iter().map(|n| n.name.as_str()).collect();
    let expected = [
        "mission",
        "takeoff",
        "explore",
        "visit(WP[0])",
        "flyto(WP[0])",
        "look(WP[0])",
        "visit(WP[1])",
        "flyto(WP[1])",
        "look(WP[1])",
        "visit(WP[2])",
        "flyto(WP[2])",
        "look(WP[2])",
        "land",
    ];
    assert_eq!(names, expected);
    assert_eq!(exec.nodes()[3].parent, Some(2));
    assert_eq!(exec.nodes()[4].parent, Some(3));
}

#[test]
fn exploration_takes_off_then_visits_the_nearest_point_next_then_lands() {
    let mut exec = Executive::new(library(), &points());
    let mut here = ctx(0.0, 0.0);
    let a = start(&mut exec, &here);
    assert_eq!(a.behaviour, Behaviour::Takeoff);
    // Nothing else may run before the takeoff is done: the flights wait for DRONE.flying.
    assert_eq!(exec.nodes()[4].state, NodeState::Waiting);
    assert!(exec.nodes()[4].reason.contains("DRONE.flying"), "{}", exec.nodes()[4].reason);
    exec.finish(a.node, Outcome::Done);
    let mut order = Vec::new();
    loop {
        match exec.step(&here) {
            Decision::Start(a) if a.behaviour == Behaviour::FlyTo => {
                let item = a.item.unwrap();
                order.push(item.index);
                here = Context { position: item.anchor, battery: 1.0, now_s: 0.0 };
                exec.finish(a.node, Outcome::Done);
                // Then it looks around there, before going on.
                let look = start(&mut exec, &here);
                assert_eq!(look.behaviour, Behaviour::LookAround);
                assert_eq!(look.item.unwrap().index, item.index);
                exec.finish(look.node, Outcome::Done);
            }
            Decision::Start(a) => {
                assert_eq!(a.behaviour, Behaviour::Land);
                assert_eq!(order, [0, 2, 1], "nearest first");
                exec.finish(a.node, Outcome::Done);
                break;
            }
            other => panic!("unexpected {other:?}"),
        }
    }
    assert_eq!(exec.step(&here), Decision::Done);
    assert!(exec.holds("EXPLORE.done") && exec.holds("WP[1].explored") && exec.holds("MISSION.done"));
}

#[test]
fn a_near_target_preempts_exploring_and_a_far_one_is_postponed() {
    let mut exec = Executive::new(library(), &points());
    let here = ctx(0.0, 0.0);
    let a = start(&mut exec, &here);
    exec.finish(a.node, Outcome::Done);
    let fly = start(&mut exec, &ctx(5.0, 0.0));
    assert_eq!(fly.item.as_ref().unwrap().index, 2, "from (5, 0) the nearest is WP[2], 2 m away");
    // A far target (20 m away) does not win over the flight 2 m from its point.
    let here = ctx(5.0, 0.0);
    let far = exec.add_item(target(7, 25.0, 0.0)).unwrap();
    assert_eq!(exec.step(&here), Decision::Continue);
    assert_eq!(exec.nodes()[far + 1].state, NodeState::Postponed, "approach(DMG[7])");
    assert!(exec.nodes()[far + 1].reason.contains("postponed"));
    // A target right here wins: the flight is preempted, not lost.
    exec.add_item(target(3, 5.0, 0.5)).unwrap();
    let approach = start(&mut exec, &here);
    assert_eq!(approach.behaviour, Behaviour::Approach);
    assert_eq!(approach.item.as_ref().unwrap().index, 3);
    assert_eq!(exec.nodes()[fly.node].state, NodeState::Postponed);
    // The approach is not interruptible; then the square, then exploring resumes.
    exec.finish(approach.node, Outcome::Done);
    let square = start(&mut exec, &here);
    assert_eq!(square.behaviour, Behaviour::InspectSquare);
    assert!(exec.add_item(target(3, 5.0, 0.6)).is_none(), "a spot seen again is not inspected twice");
    exec.finish(square.node, Outcome::Done);
    assert!(exec.holds("DMG[3].inspected"));
    let next = start(&mut exec, &here);
    assert_eq!(next.behaviour, Behaviour::FlyTo);
}

#[test]
fn landing_waits_for_a_pending_inspection() {
    let mut exec = Executive::new(library(), &[Point3::new(0.0, 0.0, 1.5)]);
    let here = ctx(0.0, 0.0);
    let a = start(&mut exec, &here);
    exec.finish(a.node, Outcome::Done);
    let fly = start(&mut exec, &here);
    exec.add_item(target(1, 30.0, 0.0));
    exec.finish(fly.node, Outcome::Done);
    let look = start(&mut exec, &here);
    exec.finish(look.node, Outcome::Done);
    // Exploration is done, but a target is pending: it is more emphasised than landing.
    let next = start(&mut exec, &here);
    assert_eq!(next.behaviour, Behaviour::Approach);
}

#[test]
fn an_unreachable_target_is_skipped_with_the_reason_after_the_retries() {
    let mut exec = Executive::new(library(), &[]);
    let here = ctx(0.0, 0.0);
    let a = start(&mut exec, &here);
    exec.finish(a.node, Outcome::Done);
    let inspect = exec.add_item(target(2, 1.0, 0.0)).unwrap();
    for attempt in 1..=3 {
        // Retries wait retry_delay_s (5 s) after a failure: the drone hovers meanwhile.
        let later = Context { now_s: 5.0 * f64::from(attempt - 1), ..here };
        if attempt > 1 {
            let sooner = Context { now_s: later.now_s - 1.0, ..here };
            assert!(matches!(exec.step(&sooner), Decision::Idle(_)), "no retry before the delay");
            assert!(
                exec.nodes()[inspect + 1].reason.contains("retry in 1 s"),
                "{}",
                exec.nodes()[inspect + 1].reason
            );
        }
        let approach = start(&mut exec, &later);
        assert_eq!(approach.behaviour, Behaviour::Approach, "attempt {attempt}");
        exec.finish(approach.node, Outcome::Failed("no path".into()));
    }
    let n = &exec.nodes()[inspect];
    assert_eq!(n.state, NodeState::Failed);
    assert!(n.reason.contains("no path") && n.reason.contains("3 attempts"), "{}", n.reason);
    assert_eq!(exec.nodes()[inspect + 2].state, NodeState::Failed, "its square too");
    // With nothing left, the drone lands.
    assert_eq!(start(&mut exec, &here).behaviour, Behaviour::Land);
}

#[test]
fn the_same_calls_give_the_same_decisions() {
    let run = || {
        let mut exec = Executive::new(library(), &points());
        let mut log = Vec::new();
        for k in 0..40 {
            let here = ctx(f64::from(k % 7), f64::from(k % 3));
            if k == 5 {
                exec.add_item(target(4, 2.0, 2.0));
            }
            let d = exec.step(&here);
            if let Decision::Start(a) = &d {
                exec.finish(a.node, if k % 4 == 0 { Outcome::Failed("x".into()) } else { Outcome::Done });
            }
            log.push(format!("{d:?}"));
        }
        log
    };
    assert_eq!(run(), run());
}

#[test]
fn bad_files_name_the_line_and_the_reason() {
    let cases = [
        ("name = \"x\"\nroot = \"m\"\n[task.m]\nbehaviour = \"fly\"\n", 4, "unknown variant"),
        ("name = \"x\"\nroot = \"m\"\n[task.m]\nsubtasks = [\"a\"]\n", 3, "unknown subtask `a`"),
        ("name = \"x\"\nroot = \"q\"\n[task.m]\nbehaviour = \"land\"\n", 2, "root task `q`"),
        (
            "name = \"x\"\nroot = \"m\"\n\n[task.m]\nbehaviour = \"land\"\npre = [\"flying\"]\n",
            4,
            "NAME.property",
        ),
        ("name = \"x\"\nroot = \"m\"\n[task.m]\nsubtasks = [\"m\"]\n", 3, "contains itself"),
        ("name = \"x\"\nroot = \"m\"\n[task.m]\nbehaviour = \"land\"\nparam = \"P\"\n", 3, "not declared"),
        ("name = \"x\"\nroot = \"m\"\n[task.m]\n", 3, "neither subtasks nor a behaviour"),
        ("name = \"x\"\nroot = \"m\"\n[task.m]\nbehaviour = \"land\"\ncolour = 1\n", 5, "unknown field"),
        ("name = \"x\"\nroot = \"m\"\n[task.m\n", 3, ""),
    ];
    for (text, line, reason) in cases {
        let e = TaskLibrary::parse(text, "m.toml").unwrap_err();
        assert_eq!(e.line, line, "{text:?}: {e}");
        assert!(e.reason.contains(reason), "{text:?}: {e}");
        assert!(e.to_string().starts_with(&format!("m.toml:{line}: ")), "{e}");
    }
}

/// Forty tasks that each list the next twice expand to 2^40 instances: refused at once (the
/// check itself walked all of them before), with the size and the limit; a chain 40 deep is too.
#[test]
fn a_mission_that_expands_without_bound_is_refused() {
    use std::fmt::Write as _;

    use crate::executive::library::{MAX_DEPTH, MAX_INSTANCES};
    let file = |subtasks: &dyn Fn(usize) -> String| {
        let mut text = String::from("name = \"x\"\nroot = \"t0\"\n");
        for i in 0..40 {
            let _ = writeln!(text, "[task.t{i}]\nsubtasks = [{}]", subtasks(i + 1));
        }
        text.push_str("[task.t40]\nbehaviour = \"land\"\n");
        text
    };
    let doubled = file(&|next| format!("\"t{next}\", \"t{next}\""));
    let e = TaskLibrary::parse(&doubled, "m.toml").unwrap_err();
    assert!(e.reason.contains(&format!("at most {MAX_INSTANCES}")), "{e}");
    assert!(e.reason.contains("2199023255551 task instances"), "{e}");
    let deep = file(&|next| format!("\"t{next}\""));
    let e = TaskLibrary::parse(&deep, "m.toml").unwrap_err();
    assert!(e.reason.contains(&format!("41 deep: at most {MAX_INSTANCES} and {MAX_DEPTH}")), "{e}");
}
