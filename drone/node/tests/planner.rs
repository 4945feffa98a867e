//! The planner node on the deterministic host: it answers `plan/onboard` against its mirror of the
//! drone's map, and a wall that appears in the map (a delta) is planned around.

use uav_autonomy::map::{MapDelta, MapParams, Occupancy};
use uav_autonomy::world::Bounds;
use uav_planning::service as planner;
use uav_protocol::lockstep::Lockstep;
use uav_protocol::msg::{PlanReply, PlanRequest, PlanStatus, Point};
use uav_protocol::{Answer, BusError, Envelope, Id, keys};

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

#[test]
fn the_planner_answers_against_its_map_mirror() {
    let id = Id::new("3").unwrap();
    let bounds = Bounds { min: [0.0, 0.0, 0.0], max: [5.0, 5.0, 3.0] };
    let params = MapParams::default();
    let mut host = Lockstep::new();
    host.add(Box::new(planner::PlannerNode::new(
        id.clone(),
        bounds,
        uav_planning::mirror::MapMirror::new(params.clone()),
        planner::PlanService::onboard(&id),
        true,
    )))
    .unwrap();
    let ask = |host: &mut Lockstep, r: &PlanRequest| -> Result<PlanReply, BusError> {
        let request = Envelope::encode(keys::plan_onboard(&id).as_str(), r)?;
        host.query(&request)?.decode()
    };
    // An empty map, unknown space free: the straight line.
    let open = ask(&mut host, &request(1)).unwrap();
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
    host.publish(keys::map_delta(&id).as_str(), &uav_planning::map_wire::delta_to_msg(&delta, 0)).unwrap();
    host.run_until(0, |_| false).unwrap();
    let around = ask(&mut host, &request(2)).unwrap();
    assert_eq!(around.map_version, 1, "the mirror took the delta");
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
    let err = ask(&mut host, &bad).unwrap_err();
    assert!(err.to_string().contains("not finite"), "{err}");
    // So is a request on the key that is not a plan request at all.
    let junk = Envelope {
        key: keys::plan_onboard(&id).as_str().to_string(),
        type_name: String::new(),
        payload: vec![1],
    };
    assert!(host.query(&junk).unwrap_err().to_string().contains("not a plan request"));
}

/// The drone's side of the map for a follower out of step: its snapshot, on request.
struct Snapshots(uav_protocol::msg::MapSnapshot, Id);

impl uav_protocol::Node for Snapshots {
    fn name(&self) -> &'static str {
        "snapshots"
    }
    fn services(&self) -> Vec<String> {
        vec![keys::map_snapshot(&self.1).as_str().to_string()]
    }
    fn period_ns(&self) -> Option<u64> {
        None
    }
    fn on_query(
        &mut self,
        _: u64,
        _: &Envelope,
        _: uav_protocol::RequestId,
        _: &mut uav_protocol::Outbox,
    ) -> Answer {
        uav_protocol::Reply::encode(&self.0).into()
    }
}

#[test]
fn a_planner_that_missed_deltas_catches_up_from_a_snapshot() {
    let id = Id::new("3").unwrap();
    let params = MapParams::default();
    let mut map = uav_autonomy::map::OccupancyMap::new(params.clone()).unwrap();
    for _ in 0..5 {
        map.insert_scan(&nalgebra::Point3::new(1.0, 2.5, 1.0), &wall_points());
    }
    let mut host = Lockstep::new();
    host.latency_ns = 1_000_000;
    let bounds = Bounds { min: [0.0, 0.0, 0.0], max: [5.0, 5.0, 3.0] };
    let mirror = uav_planning::mirror::MapMirror::new(params.clone());
    host.add(Box::new(planner::PlannerNode::new(
        id.clone(),
        bounds,
        mirror,
        planner::PlanService::onboard(&id),
        true,
    )))
    .unwrap();
    host.add(Box::new(Snapshots(uav_planning::map_wire::snapshot_to_msg(&map.snapshot(), 0), id.clone())))
        .unwrap();
    // A delta the fresh mirror cannot follow (it starts past version 0): it asks for the snapshot.
    let late = MapDelta {
        from_version: map.version(),
        to_version: map.version() + 1,
        resolution_m: 0.1,
        changes: vec![],
    };
    host.publish(keys::map_delta(&id).as_str(), &uav_planning::map_wire::delta_to_msg(&late, 0)).unwrap();
    host.run_until(10_000_000, |_| false).unwrap();
    let request = Envelope::encode(keys::plan_onboard(&id).as_str(), &request(4)).unwrap();
    let reply: PlanReply = host.query(&request).unwrap().decode().unwrap();
    assert_eq!(reply.map_version, map.version(), "the snapshot's version");
    assert!(reply.cost_m > 3.3, "around the wall the snapshot holds: {} m", reply.cost_m);
}

/// Points of a wall across the way at x = 2.5, seen from (1, 2.5, 1).
fn wall_points() -> Vec<nalgebra::Point3<f32>> {
    (0..=30u8)
        .flat_map(|y| {
            (0..=25u8).map(move |z| nalgebra::Point3::new(2.55, 1.0 + 0.1 * f32::from(y), 0.1 * f32::from(z)))
        })
        .collect()
}
