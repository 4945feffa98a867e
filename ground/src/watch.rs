//! `uav-ground watch`: a live terminal view of every drone: a progress bar of the exploration, the
//! spots inspected of those found, the mission phase, the executive's running task, mode and battery, refreshed about once a second. It ends by itself once every
//! drone that ran a mission has finished it (completed, failed, aborted or landed), or on Ctrl-C.
//! Into a pipe or a file it prints plain lines instead, each drone's line when it changes, with no
//! terminal control codes.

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

/// One frame of the view.
pub fn render(drones: &[DroneStatus]) -> String {
    let mut out = String::new();
    if drones.is_empty() {
        out.push_str("waiting for drones on the network...\n");
    }
    for d in drones {
        let (done, total) = d.exploration.unwrap_or((0, 0));
        let (inspected, found) = d.spots.unwrap_or((0, 0));
        let _ = writeln!(
            out,
            "drone {:<6} {} spots {inspected}/{found} {:<10} {:<18} mode {:<9} battery {:>4}  {}",
            d.id,
            bar(done, total),
            d.phase.as_deref().unwrap_or("-"),
            d.task.as_deref().unwrap_or("-"),
            d.mode.as_deref().unwrap_or("-"),
            d.battery.map_or_else(|| "-".into(), |b| format!("{:.0}%", b * 100.0)),
            d.last_error.as_deref().unwrap_or(""),
        );
    }
    out
}

/// True once every drone that reported a mission phase has reached a final one (and one did).
pub fn finished(drones: &[DroneStatus], seen_active: bool) -> bool {
    let phases: Vec<&str> = drones.iter().filter_map(|d| d.phase.as_deref()).collect();
    seen_active && !phases.is_empty() && phases.iter().all(|p| FINAL.contains(p))
}

/// The lines of `frame` not in `shown` (the lines printed last), in order: what a plain log of the
/// view prints.
pub fn changed<'a>(frame: &'a str, shown: &[String]) -> Vec<&'a str> {
    frame.lines().filter(|l| !shown.iter().any(|s| s == l)).collect()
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
        let frame = render(&drones);
        if terminal {
            // Clear the screen and home the cursor, then draw the frame.
            print!("\x1b[2J\x1b[H{frame}");
        } else {
            for line in changed(&frame, &shown) {
                println!("{line}");
            }
            shown = frame.lines().map(str::to_string).collect();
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
            exploration: Some((2, 4)),
            spots: Some((1, 2)),
            task: Some("approach(DMG[2])".into()),
            ..DroneStatus::default()
        };
        let view = render(&[d("Exploring")]);
        assert!(view.contains("drone 1") && view.contains("2/4") && view.contains("Exploring"), "{view}");
        assert!(view.contains("spots 1/2") && view.contains("approach(DMG[2])"), "{view}");
        assert!(!finished(&[d("Exploring")], true));
        assert!(finished(&[d("Completed")], true));
        assert!(!finished(&[d("Completed")], false), "a mission that ended before the view began");
        assert!(!finished(&[], true));
        // Piped: only what changed.
        let shown: Vec<String> = view.lines().map(str::to_string).collect();
        assert!(changed(&view, &shown).is_empty());
        let later = render(&[d("Exploring"), DroneStatus { id: "2".into(), ..d("Idle") }]);
        assert_eq!(changed(&later, &shown).len(), 1, "drone 2's line only: {later}");
    }
}
