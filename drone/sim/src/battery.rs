//! A battery that drains with thrust: a 4S LiPo whose voltage follows the remaining charge.

/// Battery parameters and state.
#[derive(Debug, Clone, PartialEq)]
pub struct Battery {
    /// Capacity, mAh.
    pub capacity_mah: f64,
    /// Current drawn at hover thrust, A.
    pub hover_current_a: f64,
    /// Current drawn by the electronics alone, A.
    pub idle_current_a: f64,
    /// Charge used so far, mAh.
    pub consumed_mah: f64,
    /// Present current, A.
    pub current_a: f64,
}

/// Cells in series.
const CELLS: f64 = 4.0;

impl Battery {
    /// A full battery.
    pub fn new(capacity_mah: f64, hover_current_a: f64) -> Self {
        Self { capacity_mah, hover_current_a, idle_current_a: 0.5, consumed_mah: 0.0, current_a: 0.0 }
    }

    /// Drains for `dt_s` at `thrust_ratio` (thrust over hover thrust; 0 when the motors are off).
    /// Current grows with thrust to the power 1.5 (rotor power).
    pub fn drain(&mut self, dt_s: f64, thrust_ratio: f64) {
        self.current_a = self.idle_current_a + self.hover_current_a * thrust_ratio.max(0.0).powf(1.5);
        self.consumed_mah += self.current_a * dt_s / 3.6;
    }

    /// Remaining charge, 0..1.
    pub fn remaining(&self) -> f64 {
        (1.0 - self.consumed_mah / self.capacity_mah).clamp(0.0, 1.0)
    }

    /// Sets the remaining charge (the low-battery fault).
    pub fn set_remaining(&mut self, remaining: f64) {
        self.consumed_mah = self.capacity_mah * (1.0 - remaining.clamp(0.0, 1.0));
    }

    /// Terminal voltage: 3.5 V per cell empty to 4.2 V full, minus a small sag under load.
    pub fn voltage_v(&self) -> f64 {
        CELLS * (3.5 + 0.7 * self.remaining()) - 0.01 * self.current_a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hover_drains_in_minutes_and_voltage_drops() {
        let mut b = Battery::new(5000.0, 20.0);
        let full = b.voltage_v();
        for _ in 0..(600 * 250) {
            b.drain(0.004, 1.0);
        }
        // 10 minutes at 20.5 A use about 3400 mAh of 5000.
        assert!((b.remaining() - 0.316).abs() < 0.01, "{}", b.remaining());
        assert!(b.voltage_v() < full - 1.0);
        b.set_remaining(0.1);
        assert!((b.remaining() - 0.1).abs() < 1e-9);
    }
}
