//! CPU and memory figures from `/proc`, as `top` and `ps` compute them.
//!
//! CPU load is a ratio of jiffy counters between two readings; the reader keeps the previous reading.
//! On systems without `/proc` every figure reads as zero rather than failing the node.

use std::fs;

/// Counters from one reading.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CpuCounters {
    /// This process's user + system time, in clock ticks.
    pub process_ticks: u64,
    /// All CPUs' busy time, in clock ticks.
    pub system_busy_ticks: u64,
    /// All CPUs' total time, in clock ticks.
    pub system_total_ticks: u64,
}

/// Memory figures.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Memory {
    /// Resident set size of this process.
    pub rss_bytes: u64,
    /// System memory in use (total minus available).
    pub system_used_bytes: u64,
    /// System memory.
    pub system_total_bytes: u64,
}

/// Parses `/proc/self/stat`: fields 14 and 15 (utime, stime) after the parenthesised command name.
pub fn parse_process_ticks(stat: &str) -> Option<u64> {
    let after_name = &stat[stat.rfind(')')? + 1..];
    let fields: Vec<&str> = after_name.split_whitespace().collect();
    // after_name starts at field 3 (state), so utime (14) is index 11 and stime (15) index 12.
    Some(fields.get(11)?.parse::<u64>().ok()? + fields.get(12)?.parse::<u64>().ok()?)
}

/// Parses the aggregate `cpu` line of `/proc/stat` into (busy, total) ticks.
pub fn parse_system_ticks(stat: &str) -> Option<(u64, u64)> {
    let line = stat.lines().find(|l| l.starts_with("cpu "))?;
    let v: Vec<u64> = line.split_whitespace().skip(1).filter_map(|f| f.parse().ok()).collect();
    if v.len() < 4 {
        return None;
    }
    // user nice system idle iowait irq softirq steal (guest time is already counted in user).
    let total: u64 = v.iter().take(8).sum();
    let idle = v[3] + v.get(4).copied().unwrap_or(0);
    Some((total - idle, total))
}

/// Parses a `Name:   123 kB` line value in bytes.
pub fn parse_kb_field(text: &str, name: &str) -> Option<u64> {
    let line = text.lines().find(|l| l.starts_with(name))?;
    let kb: u64 = line[name.len()..].trim_start_matches(':').split_whitespace().next()?.parse().ok()?;
    Some(kb * 1024)
}

/// Reads the CPU counters now.
pub fn read_cpu() -> CpuCounters {
    let process_ticks =
        fs::read_to_string("/proc/self/stat").ok().and_then(|s| parse_process_ticks(&s)).unwrap_or(0);
    let (system_busy_ticks, system_total_ticks) =
        fs::read_to_string("/proc/stat").ok().and_then(|s| parse_system_ticks(&s)).unwrap_or((0, 0));
    CpuCounters { process_ticks, system_busy_ticks, system_total_ticks }
}

/// CPU time (user + system) process `pid` has used so far, s; `None` if it cannot be read.
pub fn process_cpu_s(pid: u32) -> Option<f64> {
    let stat = fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    Some(parse_process_ticks(&stat)? as f64 / TICKS_PER_S)
}

/// Reads memory figures now.
pub fn read_memory() -> Memory {
    let status = fs::read_to_string("/proc/self/status").unwrap_or_default();
    let meminfo = fs::read_to_string("/proc/meminfo").unwrap_or_default();
    let total = parse_kb_field(&meminfo, "MemTotal").unwrap_or(0);
    let available = parse_kb_field(&meminfo, "MemAvailable").unwrap_or(total);
    Memory {
        rss_bytes: parse_kb_field(&status, "VmRSS").unwrap_or(0),
        system_used_bytes: total.saturating_sub(available),
        system_total_bytes: total,
    }
}

/// Clock ticks per second of `/proc` counters (USER_HZ, 100 on every Linux ABI we target).
pub const TICKS_PER_S: f64 = 100.0;

/// Process CPU in percent of one core and system CPU in percent of all cores between two readings
/// `elapsed_s` apart.
pub fn cpu_percent(before: CpuCounters, after: CpuCounters, elapsed_s: f64) -> (f32, f32) {
    if elapsed_s <= 0.0 {
        return (0.0, 0.0);
    }
    let process =
        after.process_ticks.saturating_sub(before.process_ticks) as f64 / TICKS_PER_S / elapsed_s * 100.0;
    let total = after.system_total_ticks.saturating_sub(before.system_total_ticks);
    let busy = after.system_busy_ticks.saturating_sub(before.system_busy_ticks);
    let system = if total == 0 { 0.0 } else { busy as f64 / total as f64 * 100.0 };
    (process as f32, system as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_process_stat_with_spaces_in_the_name() {
        let stat = "1234 (uav drone) S 1 1234 1234 0 -1 4194560 100 0 0 0 250 50 0 0 20 0 9 0 5 1000 200";
        assert_eq!(parse_process_ticks(stat), Some(300));
    }

    #[test]
    fn parses_system_stat() {
        let stat = "cpu  100 0 50 800 50 0 0 0 0 0\ncpu0 50 0 25 400 25 0 0 0 0 0\n";
        assert_eq!(parse_system_ticks(stat), Some((150, 1000)));
    }

    #[test]
    fn parses_kb_fields() {
        assert_eq!(parse_kb_field("VmRSS:\t  2048 kB\n", "VmRSS"), Some(2048 * 1024));
        assert_eq!(parse_kb_field("MemTotal: 10 kB", "MemAvailable"), None);
    }

    #[test]
    fn percentages() {
        let a = CpuCounters { process_ticks: 0, system_busy_ticks: 0, system_total_ticks: 0 };
        let b = CpuCounters { process_ticks: 50, system_busy_ticks: 100, system_total_ticks: 200 };
        assert_eq!(cpu_percent(a, b, 1.0), (50.0, 50.0));
    }

    #[test]
    fn readings_agree_with_proc_on_this_machine() {
        // Busy until the kernel has counted 0.3 s of this process's CPU time (bounded in wall
        // time): a loop timed by the wall clock got 47% of a core on a loaded machine and failed.
        let before = read_cpu();
        let start = crate::clock::Stopwatch::start();
        let mut x = 0u64;
        let wanted_ticks = (0.3 * TICKS_PER_S) as u64;
        while read_cpu().process_ticks.saturating_sub(before.process_ticks) < wanted_ticks
            && start.elapsed().as_secs_f64() < 30.0
        {
            for _ in 0..100_000 {
                x = x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            }
        }
        std::hint::black_box(x);
        let after = read_cpu();
        assert!(
            after.process_ticks - before.process_ticks >= wanted_ticks,
            "the loop's CPU time was counted"
        );
        let (process, system) = cpu_percent(before, after, start.elapsed().as_secs_f64());
        // Other tests' threads may run meanwhile: at most every core.
        let cores = std::thread::available_parallelism().map_or(1, std::num::NonZero::get) as f32;
        assert!(process > 0.0 && process <= 100.0 * cores + 10.0, "process {process}%");
        assert!(system > 0.0 && system <= 100.0, "system {system}%");
        let mem = read_memory();
        assert!(mem.rss_bytes > 1_000_000 && mem.system_total_bytes > mem.rss_bytes, "{mem:?}");
    }
}
