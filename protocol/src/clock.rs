//! Time for nodes. No node reads the wall clock: each gets a [`Clock`].
//!
//! - [`Clock::real`]: UNIX-epoch nanoseconds, sleeping on the OS timer.
//! - [`Clock::follower`]: simulation time as published by the simulator on `sim/clock`; it stands still
//!   when the simulator pauses and runs `--speed` times faster when it is sped up.
//! - [`Clock::mock`]: advanced by hand in tests.
//!
//! [`Clock::lockstep`] marks a simulated clock as run by a lockstep host, where every task shares
//! one thread and the simulation steps only once all of them wait: there, [`Clock::compute`] runs
//! heavy work at once instead of on a blocking thread (it takes no simulated time, in a fixed
//! order), and budgets count work rather than wall time, so a run repeats exactly.
//!
//! This module is the one place allowed to read the operating system's clocks.

use std::sync::Arc;
use std::time::Duration;

use tokio::sync::watch;

/// Nanoseconds since the clock's epoch.
pub type StampNs = u64;

/// One second in nanoseconds.
pub const NS_PER_S: u64 = 1_000_000_000;

/// The speed-ups a simulated clock may run at, simulated seconds per real second: the
/// simulator refuses others, and the demo checks its `--speed` against the same range before it
/// starts anything.
pub const SPEED_RANGE: (f64, f64) = (0.1, 1000.0);

/// Converts seconds to nanoseconds (negative clamps to 0).
pub fn secs_to_ns(s: f64) -> u64 {
    (s.max(0.0) * 1e9).round() as u64
}

/// Converts nanoseconds to seconds.
pub fn ns_to_secs(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

/// A duration of `s` seconds that never panics, as `Duration::from_secs_f64` does on a negative,
/// NaN or overflowing value (banned in `clippy.toml` for that): negative and NaN give zero, too
/// long gives `Duration::MAX`.
pub fn duration_s(s: f64) -> Duration {
    Duration::try_from_secs_f64(s.max(0.0)).unwrap_or(if s > 0.0 { Duration::MAX } else { Duration::ZERO })
}

/// A source of time that nodes can read and sleep on.
#[derive(Clone, Debug)]
pub struct Clock {
    inner: Inner,
    lockstep: bool,
}

#[derive(Clone, Debug)]
enum Inner {
    Real,
    // Both simulated kinds hold the latest time in a watch channel; the mock also owns the sender.
    Follower(watch::Receiver<StampNs>),
    Mock(Arc<watch::Sender<StampNs>>, watch::Receiver<StampNs>),
}

/// Feeds a follower clock (the task that subscribes to `sim/clock` owns it).
#[derive(Debug)]
pub struct ClockFeed(watch::Sender<StampNs>);

impl ClockFeed {
    /// Publishes a new simulation time; time never goes backwards.
    pub fn set(&self, now_ns: StampNs) {
        self.0.send_if_modified(|t| {
            let advanced = now_ns > *t;
            if advanced {
                *t = now_ns;
            }
            advanced
        });
    }
}

impl Clock {
    /// Real time.
    pub fn real() -> Self {
        Self { inner: Inner::Real, lockstep: false }
    }

    /// A clock that follows times fed through the returned [`ClockFeed`].
    pub fn follower() -> (Self, ClockFeed) {
        let (tx, rx) = watch::channel(0);
        (Self { inner: Inner::Follower(rx), lockstep: false }, ClockFeed(tx))
    }

    /// A hand-driven clock starting at `start_ns`.
    pub fn mock(start_ns: StampNs) -> Self {
        let (tx, rx) = watch::channel(start_ns);
        Self { inner: Inner::Mock(Arc::new(tx), rx), lockstep: false }
    }

    /// True for simulated (follower or mock) time.
    pub fn is_simulated(&self) -> bool {
        !matches!(self.inner, Inner::Real)
    }

    /// This simulated clock, run by a lockstep host (see the module docs); real time stays real.
    #[must_use]
    pub fn lockstep(self) -> Self {
        let lockstep = self.is_simulated();
        Self { lockstep, ..self }
    }

    /// True under a lockstep host.
    pub fn is_lockstep(&self) -> bool {
        self.lockstep
    }

    /// Runs CPU-heavy `work` off the async tasks: on a blocking thread, or under a lockstep host
    /// at once on this one (deterministic: nothing else runs meanwhile). A panic in `work` is an
    /// error, not a crash.
    pub async fn compute<R: Send + 'static>(
        &self,
        work: impl FnOnce() -> R + Send + 'static,
    ) -> Result<R, String> {
        if self.lockstep {
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(work))
                .map_err(|_| "the work panicked".into())
        } else {
            tokio::task::spawn_blocking(work).await.map_err(|e| e.to_string())
        }
    }

    /// Current time.
    pub fn now_ns(&self) -> StampNs {
        match &self.inner {
            Inner::Real => real_now_ns(),
            Inner::Follower(rx) | Inner::Mock(_, rx) => *rx.borrow(),
        }
    }

    /// Advances a mock clock by `dt_ns` (no effect on other kinds).
    pub fn advance(&self, dt_ns: u64) {
        if let Inner::Mock(tx, _) = &self.inner {
            tx.send_modify(|t| *t += dt_ns);
        }
    }

    /// Sleeps until the clock reads at least `deadline_ns`. Returns early only if a simulated clock's
    /// source goes away (then it returns at once rather than hang).
    pub async fn sleep_until(&self, deadline_ns: StampNs) {
        match &self.inner {
            Inner::Real => {
                let now = real_now_ns();
                if deadline_ns > now {
                    tokio::time::sleep(Duration::from_nanos(deadline_ns - now)).await;
                }
            }
            Inner::Follower(rx) | Inner::Mock(_, rx) => {
                let mut rx = rx.clone();
                // `wait_for` checks the current value first, then every change.
                let _ = rx.wait_for(|t| *t >= deadline_ns).await;
            }
        }
    }

    /// Sleeps for `dt_ns` of this clock's time.
    pub async fn sleep(&self, dt_ns: u64) {
        self.sleep_until(self.now_ns().saturating_add(dt_ns)).await;
    }
}

/// A monotonic stopwatch for measuring compute time (loop times, planning time). Measuring how long
/// work takes is not reading the time of day, so this is allowed outside [`Clock`].
#[derive(Debug, Clone, Copy)]
pub struct Stopwatch(std::time::Instant);

impl Stopwatch {
    /// Starts now.
    #[allow(clippy::disallowed_methods)]
    pub fn start() -> Self {
        Self(std::time::Instant::now())
    }

    /// Elapsed time.
    pub fn elapsed(&self) -> Duration {
        self.0.elapsed()
    }

    /// Elapsed milliseconds.
    pub fn elapsed_ms(&self) -> f64 {
        self.0.elapsed().as_secs_f64() * 1e3
    }
}

#[allow(clippy::disallowed_methods)]
fn real_now_ns() -> StampNs {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn mock_clock_wakes_sleepers_when_advanced() {
        let clock = Clock::mock(0);
        let sleeper = {
            let clock = clock.clone();
            tokio::spawn(async move {
                clock.sleep_until(5 * NS_PER_S).await;
                clock.now_ns()
            })
        };
        tokio::task::yield_now().await;
        assert!(!sleeper.is_finished());
        clock.advance(5 * NS_PER_S);
        let woke_at = tokio::time::timeout(Duration::from_secs(5), sleeper).await.unwrap().unwrap();
        assert_eq!(woke_at, 5 * NS_PER_S);
    }

    #[tokio::test]
    async fn follower_never_goes_backwards() {
        let (clock, feed) = Clock::follower();
        feed.set(10);
        feed.set(5);
        assert_eq!(clock.now_ns(), 10);
        assert!(clock.is_simulated());
    }

    #[test]
    fn real_clock_is_after_2020() {
        assert!(Clock::real().now_ns() > 1_577_836_800 * NS_PER_S);
    }
}
