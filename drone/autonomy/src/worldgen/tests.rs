use nalgebra::Point3;

use super::*;

fn worlds(site: Site, seeds: std::ops::Range<u64>) -> Vec<World> {
    seeds.map(|seed| generate(&GenParams::new(site, seed)).unwrap()).collect()
}

#[test]
fn the_same_seed_gives_the_same_world_and_another_seed_another() {
    let a = generate(&GenParams::new(Site::Plant, 3)).unwrap();
    let b = generate(&GenParams::new(Site::Plant, 3)).unwrap();
    let c = generate(&GenParams::new(Site::Plant, 4)).unwrap();
    assert_eq!(a, b);
    assert_ne!(a.boxes, c.boxes);
}

#[test]
fn generated_worlds_keep_their_promises() {
    for site in [Site::Plant, Site::Arena] {
        for w in worlds(site, 0..12) {
            let g = w.generated.as_ref().unwrap();
            // It loads as any world file does.
            let text = serde_json::to_string_pretty(&w).unwrap();
            assert_eq!(World::from_json(&text, "generated").unwrap(), w);
            assert_eq!(g.expected.len(), w.markers.len(), "{}", w.name);
            assert!(w.markers.len() >= 2 && w.exploration_points.len() >= 4, "{}", w.description);
            for m in &w.markers {
                assert!((0.1..=0.3).contains(&m.side_m) && m.id < 50, "{m:?}");
            }
            let mut reach = Reach::new(&w, g.reach_radius_m);
            let first = Point3::from(w.exploration_points[0]);
            assert!(reach.flood_from(&first));
            for p in &w.exploration_points {
                let p = Point3::from(*p);
                // The stated clearance, to the centimetre the file rounds to.
                let clearance = w.clearance_m(&p) + w.drone.radius_m;
                assert!(clearance >= g.min_clearance_m - 0.01, "{}: {p} at {clearance:.3} m", w.name);
                assert!(reach.reaches(&p, &w), "{}: {p} unreachable", w.name);
            }
            // The start is free, and the same one the simulator takes.
            let [x, y] = w.start_xy();
            let standing = Point3::new(x, y, w.drone.radius_m);
            assert!(w.boxes.iter().all(|b| b.signed_distance(&standing) >= w.drone.radius_m), "{}", w.name);
        }
    }
}

#[test]
fn each_marker_is_seen_from_an_exploration_point() {
    for site in [Site::Plant, Site::Arena] {
        let params = GenParams::new(site, 0);
        for w in worlds(site, 0..8) {
            for m in &w.markers {
                let seen = w.exploration_points.iter().any(|p| sees(&w, &Point3::from(*p), m, &params));
                assert!(seen, "{}: marker {} is seen from no point", w.name, m.id);
            }
        }
    }
}

#[test]
fn expected_outcomes_are_what_placement_on_the_true_geometry_gives() {
    let mut tally = std::collections::BTreeMap::new();
    for site in [Site::Plant, Site::Arena] {
        let params = GenParams::new(site, 0);
        for w in worlds(site, 0..12) {
            let env = Environment::world(&w);
            let validity = Validity::new(&env, DroneShape::Sphere { radius_m: 0.35 }, 0.1, 0.1);
            for (m, e) in w.markers.iter().zip(&w.generated.as_ref().unwrap().expected) {
                assert_eq!(m.id, e.id);
                let frame = marker_frame(Vector3::from(m.center), Vector3::from(m.normal));
                let vp = ViewpointParams { marker_side_m: m.side_m, ..params.viewpoints };
                let placed = place(&frame, &vp, &validity);
                match e.outcome {
                    Outcome::Ideal => assert_eq!(placed.placement, Placement::Ideal),
                    Outcome::Adjusted => assert_eq!(placed.placement, Placement::Adjusted),
                    // Infeasible, or a viewpoint the drone cannot get to.
                    Outcome::NotInspectable => assert!(!e.reason.is_empty()),
                }
                *tally.entry(format!("{:?}", e.outcome)).or_insert(0) += 1;
            }
        }
    }
    // Worlds nobody tuned for are not all easy.
    assert!(tally.len() >= 2, "{tally:?}");
}
