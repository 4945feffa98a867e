//! A campaign: generated worlds ([`uav_autonomy::worldgen`]) and the shared ones flown in the
//! lockstep host, each run judged against what its world expects: every exploration point
//! reached, every marker inspected (from the right places, [`crate::inspection`]) or refused with
//! a reason as expected, no target the world does not have, no collision. One table, one summary.

use std::collections::BTreeSet;
use std::path::Path;

use serde_json::Value;
use uav_autonomy::executive::Mission;
use uav_autonomy::world::{ExpectedMarker, Outcome, World};
use uav_autonomy::worldgen::{self, GenParams, Site};
use uav_ground::result::MissionResult;

use crate::inspection::{Adjusted, inspected_marker_problems};
use crate::lockstep::{LockstepMission, fly};

/// The repository's root (for the shipped missions and worlds).
pub const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");

/// A world to fly and how to judge it.
#[derive(Debug, Clone)]
pub struct CaseWorld {
    /// The world.
    pub world: World,
    /// Its site (the mission flown: `explore_inspect.toml` in a plant, `arena.toml` in an arena).
    pub site: Site,
    /// What each marker should come to.
    pub expected: Vec<ExpectedMarker>,
}

impl CaseWorld {
    /// The generated world of `site` and `seed`.
    pub fn generated(site: Site, seed: u64) -> anyhow::Result<Self> {
        let world = worldgen::generate(&GenParams::new(site, seed))?;
        let expected = world.generated.as_ref().map(|g| g.expected.clone()).unwrap_or_default();
        Ok(Self { world, site, expected })
    }

    /// A world file of `site` (a user's, or a shipped one), its outcomes worked out as for a
    /// generated world.
    pub fn file(path: &Path, site: Site) -> anyhow::Result<Self> {
        let world = World::load(path)?;
        let expected = match &world.generated {
            Some(g) => g.expected.clone(),
            None => worldgen::expected_outcomes(&world, &GenParams::new(site, 0)),
        };
        Ok(Self { world, site, expected })
    }
}

/// The mission file a site flies (its text).
pub fn mission_text(site: Site) -> anyhow::Result<String> {
    let name = match site {
        Site::Plant => "explore_inspect.toml",
        Site::Arena => "arena.toml",
    };
    Ok(std::fs::read_to_string(format!("{ROOT}/config/missions/{name}"))?)
}

/// One run's verdict.
#[derive(Debug, Clone)]
pub struct CaseResult {
    /// The world's name.
    pub world: String,
    /// The simulator's seed.
    pub seed: u64,
    /// Every point reached, every marker as expected, nothing phantom, no collision.
    pub ok: bool,
    /// Points reached and in the world.
    pub points: (u32, u32),
    /// Markers expected inspectable: inspected as they should be, and all of them.
    pub inspected: (usize, usize),
    /// Markers expected not inspectable: refused with a reason, and all of them.
    pub refused: (usize, usize),
    /// Collisions.
    pub collisions: u64,
    /// Closest true approach of the drone's sphere to a box, m.
    pub min_clearance_m: Option<f64>,
    /// Voxels flown into before the map had seen them ([`crate::blind`]).
    pub blind: u32,
    /// In transit, time the true heading was over 15 deg off the direction of travel, s
    /// ([`crate::heading`]).
    pub heading_off_s: f64,
    /// Mission time, s of simulated time.
    pub mission_s: f64,
    /// Wall time of the run, s.
    pub wall_s: f64,
    /// What went wrong, each in a phrase.
    pub why: Vec<String>,
    /// The mission's result, when it ran.
    pub result: Option<MissionResult>,
}

impl CaseResult {
    /// Markers with the expected outcome.
    pub fn as_expected(&self) -> usize {
        self.inspected.0 + self.refused.0
    }

    /// Markers.
    pub fn markers(&self) -> usize {
        self.inspected.1 + self.refused.1
    }
}

/// How every run of a campaign flies.
#[derive(Debug, Clone)]
pub struct Flight {
    /// The operator states each marker's printed side, as `[detection] marker_sizes`; otherwise
    /// the drone measures them.
    pub sizes_known: bool,
    /// Give up after this much simulated time, s.
    pub limit_s: f64,
    /// Write each run's flight to `<dir>/<world>-seed<N>.csv` ([`crate::trace`]).
    pub traces: Option<std::path::PathBuf>,
}

impl Default for Flight {
    fn default() -> Self {
        Self { sizes_known: false, limit_s: 2400.0, traces: None }
    }
}

/// Flies `case` with simulator `seed` as `flight` says, and judges it.
pub fn fly_case(case: &CaseWorld, seed: u64, flight: &Flight) -> CaseResult {
    let mut verdict = CaseResult {
        world: case.world.name.clone(),
        seed,
        ok: false,
        points: (0, case.world.exploration_points.len() as u32),
        inspected: (0, case.expected.iter().filter(|e| e.outcome.inspectable()).count()),
        refused: (0, case.expected.iter().filter(|e| !e.outcome.inspectable()).count()),
        collisions: 0,
        min_clearance_m: None,
        blind: 0,
        heading_off_s: 0.0,
        mission_s: 0.0,
        wall_s: 0.0,
        why: Vec::new(),
        result: None,
    };
    let text = match mission_text(case.site) {
        Ok(t) => t,
        Err(e) => {
            verdict.why.push(format!("no mission: {e}"));
            return verdict;
        }
    };
    let mission = match Mission::parse(&text, "the campaign's mission") {
        Ok(m) => m,
        Err(e) => {
            verdict.why.push(format!("bad mission: {e}"));
            return verdict;
        }
    };
    let mut m = LockstepMission::new(case.world.clone(), text, seed, flight.limit_s);
    m.trace = flight.traces.as_ref().map(|d| d.join(format!("{}-seed{seed}.csv", case.world.name)));
    if flight.sizes_known {
        m.marker_sizes = case.world.markers.iter().map(|w| (w.id, w.side_m)).collect();
    }
    match fly(&m) {
        Ok(run) => {
            verdict.wall_s = run.wall_s;
            verdict.blind = run.blind.voxels;
            verdict.heading_off_s = run.heading.off_15_s;
            judge(&mut verdict, case, &mission, &run.result);

            verdict.result = Some(run.result);
        }
        Err(e) => verdict.why.push(format!("the run failed: {e:#}")),
    }
    verdict
}

/// Fills `verdict` from `result` against what `case` expects.
pub fn judge(verdict: &mut CaseResult, case: &CaseWorld, mission: &Mission, result: &MissionResult) {
    verdict.points = (result.exploration_points_reached, result.exploration_points_total);
    verdict.collisions = result.collisions;
    verdict.min_clearance_m = result.min_clearance_m;
    verdict.mission_s = result.mission_time_s;
    let mut why = Vec::new();
    if verdict.points.0 < verdict.points.1 {
        why.push(format!("{} of {} points", verdict.points.0, verdict.points.1));
    }
    if result.collisions > 0 {
        let what: Vec<String> = result
            .contacts
            .iter()
            .map(|c| {
                let p = c.position_m;
                format!(
                    "{} at ({:.2}, {:.2}, {:.2}) at {:.0} s, {:.2} m deep",
                    c.obstacle, p[0], p[1], p[2], c.at_s, c.penetration_m
                )
            })
            .collect();
        why.push(format!("{} collision(s): {}", result.collisions, what.join(", ")));
    }
    let json = serde_json::to_value(result).unwrap_or(Value::Null);
    let no_markers = Vec::new();
    let reported = json["markers"].as_array().unwrap_or(&no_markers);
    for r in reported {
        let id = r["id"].as_u64().unwrap_or(u64::MAX);
        let phantom = !case.world.markers.iter().any(|m| u64::from(m.id) == id);
        if phantom && r["status"] != "not_found" {
            why.push(format!("marker {id} is not in the world but became a target ({})", r["status"]));
        }
    }
    for e in &case.expected {
        let Some(truth) = case.world.markers.iter().find(|m| m.id == e.id) else { continue };
        let entry = reported.iter().find(|r| r["id"] == e.id);
        let status = entry.and_then(|r| r["status"].as_str()).unwrap_or("not reported");
        let reason = entry.and_then(|r| r["reason"].as_str()).unwrap_or("");
        match (e.outcome, status) {
            (Outcome::Ideal | Outcome::Adjusted, "inspected") => {
                let problems = entry.map(|r| {
                    inspected_marker_problems(r, truth, mission, &case.world, Adjusted::AnyGoodPlace)
                });
                match problems.as_deref() {
                    Some([]) => verdict.inspected.0 += 1,
                    Some(p) => why.push(format!("marker {} inspected from the wrong place: {}", e.id, p[0])),
                    None => {}
                }
            }
            (Outcome::NotInspectable, "skipped") if !reason.is_empty() => verdict.refused.0 += 1,
            (Outcome::NotInspectable, "inspected") => {
                why.push(format!("marker {} inspected, though {}", e.id, e.reason));
            }
            (outcome, status) => why.push(format!(
                "marker {} {status}{} (expected {outcome:?})",
                e.id,
                if reason.is_empty() { String::new() } else { format!(": {reason}") }
            )),
        }
    }
    if result.phase != "Completed" && why.is_empty() && verdict.refused.1 == 0 {
        why.push(format!("the mission ended {} ({})", result.phase, result.last_error));
    }
    verdict.ok = why.is_empty();
    verdict.why = why;
}

/// The campaign's table: a row per run, and the summary line.
pub fn table(rows: &[CaseResult]) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<16} {:>4} {:<4} {:>7} {:>9} {:>7} {:>4} {:>8} {:>5} {:>9} {:>6} {:>9} {:>7}  why",
        "world",
        "seed",
        "ok",
        "points",
        "inspected",
        "refused",
        "coll",
        "min clr",
        "blind",
        "stop/look",
        "hdg>15",
        "mission",
        "wall"
    );
    for r in rows {
        let _ = writeln!(
            out,
            "{:<16} {:>4} {:<4} {:>7} {:>9} {:>7} {:>4} {:>8} {:>5} {:>9} {:>5.1}s {:>8.1}s {:>6.1}s  {}",
            r.world,
            r.seed,
            if r.ok { "yes" } else { "NO" },
            format!("{}/{}", r.points.0, r.points.1),
            format!("{}/{}", r.inspected.0, r.inspected.1),
            format!("{}/{}", r.refused.0, r.refused.1),
            r.collisions,
            r.min_clearance_m.map_or("-".to_string(), |c| format!("{c:.3}m")),
            r.blind,
            r.result.as_ref().map_or("-".to_string(), |m| format!("{}/{}", m.unseen.stops, m.unseen.looks)),
            r.heading_off_s,
            r.mission_s,
            r.wall_s,
            r.why.join("; "),
        );
    }
    out.push_str(&summary(rows));
    out.push('\n');
    out
}

/// The summary line.
pub fn summary(rows: &[CaseResult]) -> String {
    let ok = rows.iter().filter(|r| r.ok).count();
    let markers: usize = rows.iter().map(CaseResult::markers).sum();
    let as_expected: usize = rows.iter().map(CaseResult::as_expected).sum();
    let collisions: u64 = rows.iter().map(|r| r.collisions).sum();
    let worlds: BTreeSet<&str> = rows.iter().map(|r| r.world.as_str()).collect();
    let min = rows.iter().filter_map(|r| r.min_clearance_m).reduce(f64::min);
    let blind_runs = rows.iter().filter(|r| r.blind > 0).count();
    let blind: u32 = rows.iter().map(|r| r.blind).sum();
    let pct = |a: usize, b: usize| if b == 0 { 100.0 } else { 100.0 * a as f64 / b as f64 };
    format!(
        "summary: {} worlds, {} runs: {ok} succeeded ({:.1}%); markers as expected {as_expected}/{markers} ({:.1}%); {collisions} collision(s); minimum true clearance {}; {blind_runs} run(s) flew into {blind} unseen voxel(s)",
        worlds.len(),
        rows.len(),
        pct(ok, rows.len()),
        pct(as_expected, markers),
        min.map_or("-".to_string(), |c| format!("{c:.3} m")),
    )
}

/// Runs `jobs` cases at a time on threads (each lockstep run is one thread's), in the order
/// given; `done` hears of each as it ends.
pub fn run_all(
    cases: Vec<(CaseWorld, u64)>,
    jobs: usize,
    flight: &Flight,
    done: &(dyn Fn(&CaseResult) + Sync),
) -> Vec<CaseResult> {
    let queue = std::sync::Mutex::new(cases.into_iter().enumerate());
    let results = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..jobs.max(1) {
            s.spawn(|| {
                loop {
                    let next = queue.lock().map_or(None, |mut q| q.next());
                    let Some((k, (case, seed))) = next else { break };
                    let r = fly_case(&case, seed, flight);
                    done(&r);
                    if let Ok(mut v) = results.lock() {
                        v.push((k, r));
                    }
                }
            });
        }
    });
    let mut v = results.into_inner().unwrap_or_default();
    v.sort_by_key(|(k, _)| *k);
    v.into_iter().map(|(_, r)| r).collect()
}
