//! `uav-ground watch`: a live terminal view of every drone: its mission time (the drone's, as in
//! `mission.json`), a progress bar of the exploration, the spots inspected of those found, the
//! mission phase, the executive's running task, mode and battery, refreshed about once a second. It
//! ends by itself once every drone that ran a mission has finished it (completed, failed, aborted
//! or landed), or on Ctrl-C. Into a pipe or a file it prints plain lines instead, each drone's line
//! when anything but its clock changed, with no terminal control codes.

use std::fmt::Write as _;
use std::io::IsTerminal as _;
use std::time::Duration;

use uav_protocol::Bus;

use crate::status::{self, DroneStatus};

/// Width of the progress bar, characters.
const BAR: usize = 24;

/// Phases that end a mission.
const FINAL: [&str; 4] = ["Completed", "Failed", "Aborted", "Landed"];

/// A progress bar for `done` of `total`.
pub fn bar(done: u32, total: u32) -> String {
    let filled =
        if total == 0 { 0 } else { (done.min(total) as usize * BAR).div_ceil(total as usize).min(BAR) };
    format!("[{}{}] {done}/{total}", "#".repeat(filled), ".".repeat(BAR - filled))
}

/// One drone's line; with `clock`, its mission time first.
fn line(d: &DroneStatus, clock: bool) -> String {
    let time = match (clock, d.mission_time_s) {
        (false, _) => String::new(),
        (true, Some(t)) => format!("{t:>7.1} s  "),
        (true, None) => format!("{:>7} s  ", "-"),
    };
    format!(
        "{time}drone {:<6} {} spots {} {:<10} {:<18} mode {:<9} battery {:>4}  {}",
        d.id,
        bar(d.exploration_points_reached.unwrap_or(0), d.exploration_points_total.unwrap_or(0)),
        d.spots().unwrap_or_else(|| "0/0".into()),
        d.phase.as_deref().unwrap_or("-"),
        d.task.as_deref().unwrap_or("-"),
        d.mode.as_deref().unwrap_or("-"),
        d.battery_pct.map_or_else(|| "-".into(), |b| format!("{b:.0}%")),
        d.last_error.as_deref().unwrap_or(""),
    )
}

/// One frame of the view.
pub fn render(drones: &[DroneStatus]) -> String {
    let mut out = String::new();
    if drones.is_empty() {
        out.push_str("waiting for drones on the network...\n");
    }
    for d in drones {
        let _ = writeln!(out, "{}", line(d, true));
    }
    out
}

/// True once every drone that reported a mission phase has reached a final one (and one did).
pub fn finished(drones: &[DroneStatus], seen_active: bool) -> bool {
    let phases: Vec<&str> = drones.iter().filter_map(|d| d.phase.as_deref()).collect();
    seen_active && !phases.is_empty() && phases.iter().all(|p| FINAL.contains(p))
}

/// What a plain log of the view prints: the line (with its clock) of each drone whose line without
/// the clock is not in `shown` (those printed last), in order; `shown` becomes the new ones.
pub fn changed(drones: &[DroneStatus], shown: &mut Vec<String>) -> Vec<String> {
    let now: Vec<String> = drones.iter().map(|d| line(d, false)).collect();
    let lines =
        drones.iter().zip(&now).filter(|(_, l)| !shown.contains(l)).map(|(d, _)| line(d, true)).collect();
    *shown = now;
    lines
}

/// Runs the view until the missions end or `stop` resolves.
pub async fn run(bus: &Bus, stop: impl Future<Output = ()>) -> anyhow::Result<()> {
    tokio::pin!(stop);
    let mut seen_active = false;
    let terminal = std::io::stdout().is_terminal();
    let mut shown: Vec<String> = Vec::new();
    loop {
        let drones = tokio::select! {
            () = &mut stop => return Ok(()),
            d = status::collect(bus, Duration::from_secs(1)) => d?,
        };
        seen_active |=
            drones.iter().any(|d| d.phase.as_deref().is_some_and(|p| !FINAL.contains(&p) && p != "Idle"));
        if terminal {
            // Clear the screen and home the cursor, then draw the frame.
            print!("\x1b[2J\x1b[H{}", render(&drones));
        } else {
            for line in changed(&drones, &mut shown) {
                println!("{line}");
            }
        }
        if finished(&drones, seen_active) {
            println!("all missions ended");
            return Ok(());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bars_fill_with_progress_and_the_view_ends_with_the_missions() {
        assert_eq!(bar(0, 10), format!("[{}] 0/10", ".".repeat(BAR)));
        assert_eq!(bar(10, 10), format!("[{}] 10/10", "#".repeat(BAR)));
        assert_eq!(bar(5, 10).matches('#').count(), BAR / 2);
        assert_eq!(bar(3, 0), format!("[{}] 3/0", ".".repeat(BAR)));
        let d = |phase: &str| DroneStatus {
            id: "1".into(),
            phase: Some(phase.into()),
            exploration_points_reached: Some(2),
            exploration_points_total: Some(4),
            spots_inspected: Some(1),
            spots_found: Some(2),
            mission_time_s: Some(12.34),
            task: Some("approach(DMG[2])".into()),
            ..DroneStatus::default()
        };
        let view = render(&[d("Exploring")]);
        assert!(view.contains("drone 1") && view.contains("2/4") && view.contains("Exploring"), "{view}");
        assert!(view.contains("spots 1/2") && view.contains("approach(DMG[2])"), "{view}");
        assert!(view.starts_with("   12.3 s  drone 1"), "mission time first: {view}");
        assert!(!finished(&[d("Exploring")], true));
        assert!(finished(&[d("Completed")], true));
        assert!(!finished(&[d("Completed")], false), "a mission that ended before the view began");
        assert!(!finished(&[], true));
        // Piped: only what changed, the clock aside.
        let mut shown = Vec::new();
        assert_eq!(changed(&[d("Exploring")], &mut shown).len(), 1);
        let later = DroneStatus { mission_time_s: Some(13.5), ..d("Exploring") };
        assert!(changed(std::slice::from_ref(&later), &mut shown).is_empty(), "only the clock moved");
        let two = changed(&[later, DroneStatus { id: "2".into(), ..d("Idle") }], &mut shown);
        assert_eq!(two.len(), 1, "drone 2's line only: {two:?}");
        assert!(two[0].contains("drone 2") && two[0].contains("12.3 s"), "{two:?}");
    }
}
