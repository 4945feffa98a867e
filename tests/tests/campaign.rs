//! A small campaign on worlds nobody tuned for (`uav_e2e::campaign`): generated plants and arenas
//! flown in the lockstep host, each judged against the outcomes its world expects. The full
//! campaign (50 worlds x 2 seeds) is `scripts/campaign.sh`; this is its safety net in every run.

use uav_autonomy::worldgen::Site;
use uav_e2e::campaign::{CaseWorld, Flight, fly_case, table};

/// The generated worlds every test run flies (generator seeds): an arena of stacks beside its
/// points with markers of 0.1 and 0.25 m, one whose two markers sit low and need adjusted
/// viewpoints, and a hall with five markers of 0.1 to 0.3 m and points 0.5 m from its walls.
const ARENAS: [u64; 2] = [4, 6];
const PLANTS: [u64; 1] = [1];

#[test]
fn generated_worlds_fly_as_their_worlds_expect() {
    let _shared = crate::processes::beside_lockstep_runs();
    let mut cases = Vec::new();
    for seed in ARENAS {
        cases.push(CaseWorld::generated(Site::Arena, seed).unwrap());
    }
    for seed in PLANTS {
        cases.push(CaseWorld::generated(Site::Plant, seed).unwrap());
    }
    let rows: Vec<_> = cases.iter().map(|c| fly_case(c, 1, &Flight::default())).collect();
    let text = table(&rows);
    println!("{text}");
    for r in &rows {
        assert!(r.ok, "{} seed {}: {}\n{text}", r.world, r.seed, r.why.join("; "));
        assert_eq!(r.collisions, 0);
    }
}
