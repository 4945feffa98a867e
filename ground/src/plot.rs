//! SVG plots of the report: a data-to-pixel frame with axes at round ticks (1, 2 or 5 times a
//! power of ten, as a person would draw them), and the yaw unwrapped into degrees.

use std::fmt::Write as _;

/// Maps data coordinates into an SVG box.
pub struct Frame {
    /// Data range along x.
    pub x0: f64,
    /// Its end.
    pub x1: f64,
    /// Data range along y.
    pub y0: f64,
    /// Its end.
    pub y1: f64,
    /// The box in SVG units: left edge.
    pub left: f64,
    /// Top edge.
    pub top: f64,
    /// Width.
    pub width: f64,
    /// Height.
    pub height: f64,
}

/// Round tick values within `lo..=hi`: a step of 1, 2 or 5 times a power of ten giving about
/// `target` ticks (at least two for any range that is not empty).
pub fn ticks(lo: f64, hi: f64, target: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
        return vec![lo];
    }
    let rough = (hi - lo) / target.max(1) as f64;
    let power = 10f64.powf(rough.log10().floor());
    let step =
        [1.0, 2.0, 5.0, 10.0].into_iter().map(|m| m * power).find(|s| *s >= rough).unwrap_or(10.0 * power);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    // Multiples of the step (a fraction as a division), so no tick reads 1.4500000000000002.
    let per_unit = (1.0 / step).round();
    (first..=last).map(|k| if step < 1.0 { k as f64 / per_unit } else { k as f64 * step }).collect()
}

/// Decimals that show a tick step of `step` exactly.
fn decimals(ticks: &[f64]) -> usize {
    let step = match ticks {
        [a, b, ..] => (b - a).abs(),
        _ => 1.0,
    };
    (-step.log10().floor()).max(0.0) as usize
}

impl Frame {
    /// The pixel x of data `v`.
    pub fn x(&self, v: f64) -> f64 {
        self.left + (v - self.x0) / (self.x1 - self.x0).max(1e-9) * self.width
    }

    /// The pixel y of data `v` (up is up).
    pub fn y(&self, v: f64) -> f64 {
        self.top + self.height - (v - self.y0) / (self.y1 - self.y0).max(1e-9) * self.height
    }

    /// The box, the axes' round ticks with their labels and grid lines, and the axis names.
    pub fn axes(&self, svg: &mut String, x_label: &str, y_label: &str) {
        let (l, t, w, h) = (self.left, self.top, self.width, self.height);
        let _ =
            write!(svg, r##"<rect x="{l}" y="{t}" width="{w}" height="{h}" fill="none" stroke="#444"/>"##);
        let xs = ticks(self.x0, self.x1, 6);
        let xd = decimals(&xs);
        for v in &xs {
            let px = self.x(*v);
            let _ = write!(
                svg,
                r##"<line x1="{px:.1}" y1="{t}" x2="{px:.1}" y2="{:.1}" stroke="#eee"/><text x="{px:.1}" y="{:.1}" font-size="11" text-anchor="middle">{v:.xd$}</text>"##,
                t + h,
                t + h + 14.0
            );
        }
        let ys = ticks(self.y0, self.y1, 5);
        let yd = decimals(&ys);
        for v in &ys {
            let py = self.y(*v);
            let _ = write!(
                svg,
                r##"<line x1="{l}" y1="{py:.1}" x2="{:.1}" y2="{py:.1}" stroke="#eee"/><text x="{:.1}" y="{:.1}" font-size="11" text-anchor="end">{v:.yd$}</text>"##,
                l + w,
                l - 4.0,
                py + 4.0
            );
        }
        let _ = write!(
            svg,
            r#"<text x="{:.1}" y="{:.1}" font-size="12" text-anchor="middle">{x_label}</text><text x="{:.1}" y="{:.1}" font-size="12">{y_label}</text>"#,
            l + w / 2.0,
            t + h + 30.0,
            l,
            t - 6.0
        );
    }
}

/// Yaw angles in radians as continuous degrees: each step of more than half a turn is taken the
/// short way, so a heading through +-180 degrees reads 179, 181, not 179, -179.
pub fn unwrapped_deg(yaw_rad: impl IntoIterator<Item = f64>) -> Vec<f64> {
    let mut out: Vec<f64> = Vec::new();
    for y in yaw_rad {
        let d = y.to_degrees();
        let v = match out.last() {
            Some(&prev) if d.is_finite() && prev.is_finite() => {
                prev + (d - prev + 180.0).rem_euclid(360.0) - 180.0
            }
            _ => d,
        };
        out.push(v);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_inside_the_range() {
        assert_eq!(ticks(0.0, 10.0, 5), vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
        assert_eq!(ticks(1.08, 9.85, 5), vec![2.0, 4.0, 6.0, 8.0]);
        assert_eq!(ticks(0.0, 511.1, 6), vec![0.0, 100.0, 200.0, 300.0, 400.0, 500.0]);
        let small = ticks(1.41, 1.62, 5);
        assert_eq!(small, vec![1.45, 1.5, 1.55, 1.6]);
        assert_eq!(decimals(&small), 2);
        assert_eq!(ticks(2.0, 2.0, 5), vec![2.0], "an empty range");
    }

    #[test]
    fn yaw_is_unwrapped_through_the_half_turn() {
        let pi = std::f64::consts::PI;
        let deg = unwrapped_deg([pi - 0.02, -pi + 0.02, -pi + 0.5, 0.0]);
        assert!((deg[0] - 178.854).abs() < 1e-2 && (deg[1] - 181.146).abs() < 1e-2, "{deg:?}");
        assert!((deg[2] - 208.648).abs() < 1e-2, "{deg:?}");
        assert!((deg[3] - 360.0).abs() < 1e-6, "a whole turn on, not back: {deg:?}");
    }
}
