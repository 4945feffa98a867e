//! The planner service over real Zenoh sessions: it answers `plan/onboard` against its mirror of
//! the drone's map, and a wall that appears in the map (a delta) is planned around.

use std::time::Duration;

use tokio::sync::watch;
use uav_autonomy::map::{MapDelta, MapParams, Occupancy};
use uav_autonomy::world::Bounds;
use uav_planning::service as planner;
use uav_protocol::msg::{PlanRequest, PlanStatus, Point};
use uav_protocol::{Clock, Id, keys};

fn request(id: u64) -> PlanRequest {
    PlanRequest {
        request_id: id,
        start: Point { x: 1.0, y: 2.5, z: 1.0 },
        goal: Point { x: 4.0, y: 2.5, z: 1.0 },
        goal_tolerance_m: 0.05,
        budget_ms: 300,
        radius_m: 0.3,
        cruise_speed_m_s: 0.5,
        seed: 1,
        ..PlanRequest::default()
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_planner_answers_against_its_map_mirror() {
    let (drone_bus, ground, _) = uav_protocol::testing::loopback_pair().await.unwrap();
    let id = Id::new("3").unwrap();
    let bounds = Bounds { min: [0.0, 0.0, 0.0], max: [5.0, 5.0, 3.0] };
    let params = MapParams::default();
    let (stop, stop_rx) = watch::channel(false);
    let node = tokio::spawn(planner::run(
        uav_protocol::NodeContext::new(id.clone(), drone_bus.clone(), Clock::real(), stop_rx),
        bounds,
        uav_planning::mirror::MapMirror::new(params.clone()),
        planner::PlanService::onboard(&id),
    ));
    let ask = |r: PlanRequest| {
        let ground = ground.clone();
        let id = id.clone();
        async move {
            for _ in 0..50 {
                if let Ok(reply) = ground.query(&keys::plan_onboard(&id), &r, Duration::from_secs(5)).await {
                    return reply;
                }
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
            panic!("plan/onboard never answered");
        }
    };
    // An empty map, unknown space free: the straight line.
    let open = ask(request(1)).await;
    assert_eq!((open.status, open.request_id, open.path.len()), (PlanStatus::Exact, 1, 2));
    assert!((open.cost_m - 3.0).abs() < 1e-9);
    assert!(!open.trajectory.is_empty() && open.planner_host == "onboard");
    // A wall across the way at x = 2.5 (y 1..4, z 0..2.5), as a delta from the drone's map.
    let mut changes = Vec::new();
    for y in 10..40 {
        for z in 0..25 {
            changes.push(([25, y, z], Occupancy::Occupied));
        }
    }
    let delta = MapDelta { from_version: 0, to_version: 1, resolution_m: params.resolution_m, changes };
    let mut deltas = ground.publisher(&keys::map_delta(&id)).await.unwrap();
    let mut around = None;
    for _ in 0..100 {
        deltas.put(&uav_planning::map_wire::delta_to_msg(&delta, 0)).await.unwrap();
        let r = ask(request(2)).await;
        if r.map_version == 1 {
            around = Some(r);
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let around = around.expect("the mirror never took the delta");
    assert_eq!(around.status, PlanStatus::Exact);
    assert!(around.cost_m > 3.3, "goes around the wall: {} m", around.cost_m);
    // Every waypoint keeps the drone's radius from the wall's box [2.5, 2.6] x [1, 4] x [0, 2.5].
    for p in &around.path {
        let gap = |v: f64, lo: f64, hi: f64| (lo - v).max(v - hi).max(0.0);
        let d = (gap(p.x, 2.5, 2.6).powi(2) + gap(p.y, 1.0, 4.0).powi(2) + gap(p.z, 0.0, 2.5).powi(2)).sqrt();
        assert!(d >= 0.3 - 0.005, "{p:?} is {d:.3} m from the wall");
    }
    // A malformed request is refused with a reason.
    let mut bad = request(3);
    bad.start.x = f64::NAN;
    let err = ground.query(&keys::plan_onboard(&id), &bad, Duration::from_secs(5)).await.unwrap_err();
    assert!(err.to_string().contains("not finite"), "{err}");
    stop.send_replace(true);
    node.await.unwrap().unwrap();
}
