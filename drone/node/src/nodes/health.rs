//! The health node: process and system CPU, memory and every node's loop times, at a fixed rate.
//! These figures feed the offload decision, so they come straight from `/proc` (see `proc_stats`).

use uav_protocol::clock::{StampNs, Stopwatch, secs_to_ns};
use uav_protocol::host::LoopMonitor;
use uav_protocol::keys::{self, Id};
use uav_protocol::msg::{FcState, Header, Health, NodeLoop};
use uav_protocol::{Envelope, Input, Node, Outbox};

use std::sync::atomic::Ordering::Relaxed;

use uav_protocol::proc_stats::{self, CpuCounters};

/// Publishes `uav/<id>/health`.
pub struct HealthNode {
    id: Id,
    period_ns: u64,
    monitor: LoopMonitor,
    last: Option<(Stopwatch, CpuCounters)>,
    cpu_pct: (f32, f32),
    link_rtt_ms: f32,
    mapping: Option<std::sync::Arc<crate::nodes::mapping::MappingStats>>,
    detection: Option<std::sync::Arc<crate::nodes::detection::DetectionStats>>,
}

/// Shortest real-time window for a CPU figure, s: /proc counts in 10 ms ticks, so shorter windows
/// (a sped-up simulation reports many times per real second) would read mostly zeros.
const MIN_CPU_WINDOW_S: f64 = 1.0;

impl HealthNode {
    /// A health node for drone `id`, reporting at `rate_hz`, reading loop times from `monitor`.
    pub fn new(id: Id, rate_hz: f64, monitor: LoopMonitor) -> Self {
        Self {
            id,
            period_ns: secs_to_ns(1.0 / rate_hz),
            monitor,
            last: None,
            cpu_pct: (0.0, 0.0),
            link_rtt_ms: f32::NAN,
            mapping: None,
            detection: None,
        }
    }

    /// Also reports the mapping node's dropped frames.
    #[must_use]
    pub fn with_mapping(mut self, stats: std::sync::Arc<crate::nodes::mapping::MappingStats>) -> Self {
        self.mapping = Some(stats);
        self
    }

    /// Also reports the detection node's counters.
    #[must_use]
    pub fn with_detection(mut self, stats: std::sync::Arc<crate::nodes::detection::DetectionStats>) -> Self {
        self.detection = Some(stats);
        self
    }

    /// Builds one report from the counters since the previous call.
    fn report(&mut self, now_ns: StampNs) -> Health {
        let cpu = proc_stats::read_cpu();
        // CPU load is compute per real second, whatever the simulation speed, hence the stopwatch;
        // the figure is refreshed once its window holds a full real second.
        match self.last {
            Some((since, before)) if since.elapsed().as_secs_f64() >= MIN_CPU_WINDOW_S => {
                self.cpu_pct = proc_stats::cpu_percent(before, cpu, since.elapsed().as_secs_f64());
                self.last = Some((Stopwatch::start(), cpu));
            }
            Some(_) => {}
            None => self.last = Some((Stopwatch::start(), cpu)),
        }
        let (cpu_process_pct, cpu_system_pct) = self.cpu_pct;
        let memory = proc_stats::read_memory();
        let loops = self
            .monitor
            .take_window()
            .into_iter()
            .map(|(name, s)| NodeLoop {
                name,
                mean_ms: if s.count == 0 { 0.0 } else { (s.total_ms / s.count as f64) as f32 },
                max_ms: s.max_ms as f32,
                count: s.count,
            })
            .collect();
        Health {
            header: Header::new(now_ns, ""),
            process: "uav-drone".into(),
            cpu_process_pct,
            cpu_system_pct,
            memory_rss_bytes: memory.rss_bytes,
            memory_system_used_bytes: memory.system_used_bytes,
            memory_system_total_bytes: memory.system_total_bytes,
            loops,
            link_rtt_ms: self.link_rtt_ms,
            dropped_frames: self.mapping.as_ref().map_or(0, |m| m.dropped_frames.load(Relaxed)),
            detection_frames: self.detection.as_ref().map_or(0, |d| d.processed_frames.load(Relaxed)),
            detection_skipped_frames: self.detection.as_ref().map_or(0, |d| d.skipped_frames.load(Relaxed)),
            markers_detected: self.detection.as_ref().map_or(0, |d| d.markers.load(Relaxed)),
            malformed_inputs: uav_protocol::bus::malformed_inputs(),
        }
    }
}

impl Node for HealthNode {
    fn name(&self) -> &'static str {
        "health"
    }
    fn period_ns(&self) -> Option<u64> {
        Some(self.period_ns)
    }
    fn inputs(&self) -> Vec<Input> {
        // The fc node measures the autopilot link's round trip; health reports it with the rest.
        vec![Input::of(&keys::fc_state(&self.id))]
    }
    fn on_message(&mut self, _now_ns: StampNs, msg: &Envelope, _out: &mut Outbox) {
        match msg.decode::<FcState>() {
            Ok(state) => self.link_rtt_ms = state.link_rtt_ms,
            Err(e) => tracing::warn!("health: {e}"),
        }
    }
    fn on_tick(&mut self, now_ns: StampNs, out: &mut Outbox) {
        let report = self.report(now_ns);
        out.publish(&keys::health(&self.id), &report);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use uav_protocol::lockstep::Lockstep;

    #[test]
    fn publishes_health_with_loop_times() {
        let monitor = LoopMonitor::default();
        monitor.record("mapping", 2.0);
        monitor.record("mapping", 4.0);
        let id = Id::new("1").unwrap();
        let detection = std::sync::Arc::new(crate::nodes::detection::DetectionStats::default());
        detection.processed_frames.store(7, Relaxed);
        detection.skipped_frames.store(2, Relaxed);
        detection.markers.store(3, Relaxed);
        let mut host = Lockstep::new();
        host.add(Box::new(HealthNode::new(id, 1.0, monitor).with_detection(detection))).unwrap();
        let tap = host.tap("uav/1/health").unwrap();
        host.run_until(2_000_000_000, |_| false).unwrap();
        let reports = host.tapped(tap).decoded::<Health>();
        assert_eq!(reports.len(), 3);
        let first = &reports[0].1;
        assert_eq!(
            first.loops,
            vec![NodeLoop { name: "mapping".into(), mean_ms: 3.0, max_ms: 4.0, count: 2 }]
        );
        assert!(first.memory_rss_bytes > 0);
        let counts = (first.detection_frames, first.detection_skipped_frames, first.markers_detected);
        assert_eq!(counts, (7, 2, 3));
        assert_eq!(reports[1].1.loops[0].count, 0, "each report covers its own window");
    }
}
