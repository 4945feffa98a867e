//! The boxes of a generated site: plant-like halls (tanks, pipe racks on posts, low and elevated,
//! walls, columns, skids, yawed blocks) and arenas of cardboard boxes and stacks. Items are placed
//! at random with a gap between their footprints wide enough to fly through; what the gaps leave
//! connected is checked afterwards ([`super::reach`]), not assumed.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::world::{Bounds, WorldBox};

/// One placed item: its boxes (a rack is a pipe and its posts) and its footprint's extent.
struct Item {
    boxes: Vec<WorldBox>,
}

/// The axis-aligned extent of a box's footprint, grown by `gap_m`: [xmin, ymin, xmax, ymax].
fn footprint(b: &WorldBox, gap_m: f64) -> [f64; 4] {
    let c = b.corners();
    let (xs, ys) = (c.iter().map(|p| p.x), c.iter().map(|p| p.y));
    [
        xs.clone().fold(f64::INFINITY, f64::min) - gap_m,
        ys.clone().fold(f64::INFINITY, f64::min) - gap_m,
        xs.fold(f64::NEG_INFINITY, f64::max) + gap_m,
        ys.fold(f64::NEG_INFINITY, f64::max) + gap_m,
    ]
}

fn overlap(a: &[f64; 4], b: &[f64; 4]) -> bool {
    a[0] < b[2] && b[0] < a[2] && a[1] < b[3] && b[1] < a[3]
}

/// A site being laid out.
pub struct Layout {
    pub bounds: Bounds,
    items: Vec<Item>,
    /// Every footprint placed so far (grown by half its gap; a new one grows by its half too).
    taken: Vec<[f64; 4]>,
    counts: std::collections::BTreeMap<&'static str, usize>,
}

impl Layout {
    fn new(bounds: Bounds) -> Self {
        Self { bounds, items: Vec::new(), taken: Vec::new(), counts: std::collections::BTreeMap::new() }
    }

    fn name(&mut self, kind: &'static str) -> String {
        let n = self.counts.entry(kind).or_insert(0);
        *n += 1;
        format!("{kind}_{n}")
    }

    /// Places `make(x, y, yaw)` at up to 60 random spots until its boxes fit inside the bounds
    /// (with `border_m` to the walls) and its footprint keeps `gap_m` to every other item's.
    fn place(
        &mut self,
        rng: &mut ChaCha8Rng,
        gap_m: f64,
        border_m: f64,
        yaw_deg: f64,
        make: &dyn Fn(&mut Self, f64, f64, f64) -> Vec<WorldBox>,
    ) -> bool {
        let b = self.bounds;
        for _ in 0..60 {
            let x = rng.random_range(b.min[0]..b.max[0]);
            let y = rng.random_range(b.min[1]..b.max[1]);
            let boxes = make(self, x, y, yaw_deg);
            let inside = boxes.iter().all(|bx| {
                bx.corners().iter().all(|c| {
                    c.x >= b.min[0] + border_m
                        && c.x <= b.max[0] - border_m
                        && c.y >= b.min[1] + border_m
                        && c.y <= b.max[1] - border_m
                        && c.z >= b.min[2] - 1e-9
                        && c.z <= b.max[2] + 1e-9
                })
            });
            let feet: Vec<[f64; 4]> = boxes.iter().map(|bx| footprint(bx, gap_m / 2.0)).collect();
            if inside && !feet.iter().any(|f| self.taken.iter().any(|t| overlap(f, t))) {
                self.taken.extend(feet);
                self.items.push(Item { boxes });
                return true;
            }
        }
        false
    }

    /// Every box placed.
    pub fn boxes(self) -> Vec<WorldBox> {
        self.items.into_iter().flat_map(|i| i.boxes).collect()
    }
}

fn boxed(name: String, kind: &str, center: [f64; 3], size: [f64; 3], yaw_deg: f64) -> WorldBox {
    WorldBox { name, kind: kind.into(), center, size, yaw_deg }
}

/// A yaw: axis-aligned mostly, sometimes turned (the "yawed boxes" of real plants).
fn some_yaw(rng: &mut ChaCha8Rng, turned: f64) -> f64 {
    if rng.random_bool(turned) { rng.random_range(10.0..80.0) } else { 0.0 }
}

/// A plant-like hall (14-22 m by 8-12 m, 4-5 m high).
pub fn plant(rng: &mut ChaCha8Rng) -> Layout {
    let (l, w, h) = (rng.random_range(14.0..22.0), rng.random_range(8.0..12.0), rng.random_range(4.0..5.0));
    let mut s = Layout::new(Bounds { min: [0.0, 0.0, 0.0], max: [l, w, h] });
    let gap = |rng: &mut ChaCha8Rng| rng.random_range(1.3..2.0);
    for _ in 0..rng.random_range(2..=4) {
        let (a, b, t) = (rng.random_range(1.5..3.0), rng.random_range(1.5..3.0), rng.random_range(2.0..3.6));
        let (g, yaw) = (gap(rng), some_yaw(rng, 0.25));
        s.place(rng, g, 0.2, yaw, &|s, x, y, yaw| {
            vec![boxed(s.name("tank"), "tank", [x, y, t / 2.0], [a, b, t], yaw)]
        });
    }
    for _ in 0..rng.random_range(1..=2) {
        let (len, t) = (rng.random_range(3.0..6.0), rng.random_range(2.5..h));
        let along_y = rng.random_bool(0.5);
        let size = if along_y { [0.25, len, t] } else { [len, 0.25, t] };
        let g = gap(rng);
        s.place(rng, g, 0.0, 0.0, &|s, x, y, _| {
            vec![boxed(s.name("wall"), "wall", [x, y, t / 2.0], size, 0.0)]
        });
    }
    for _ in 0..rng.random_range(1..=3) {
        let side = rng.random_range(0.3..0.6);
        let g = gap(rng);
        s.place(rng, g, 0.3, 0.0, &|s, x, y, _| {
            vec![boxed(s.name("column"), "column", [x, y, h / 2.0], [side, side, h], 0.0)]
        });
    }
    for _ in 0..rng.random_range(1..=2) {
        let (a, b, t) = (rng.random_range(1.2..2.5), rng.random_range(0.9..1.5), rng.random_range(0.6..1.2));
        let (g, yaw) = (gap(rng), some_yaw(rng, 0.4));
        s.place(rng, g, 0.2, yaw, &|s, x, y, yaw| {
            vec![boxed(s.name("skid"), "skid", [x, y, t / 2.0], [a, b, t], yaw)]
        });
    }
    for _ in 0..rng.random_range(1..=2) {
        // Low racks (the pipe at 0.6-1.0 m: the drone flies over or around) and elevated ones
        // (at 2.5-3.2 m: it flies under).
        let low = rng.random_bool(0.5);
        let z = if low { rng.random_range(0.6..1.0) } else { rng.random_range(2.5..3.2_f64.min(h - 0.4)) };
        let (len, depth, thick) =
            (rng.random_range(3.0..5.5), rng.random_range(0.4..0.7), rng.random_range(0.3..0.45));
        let along_y = rng.random_bool(0.5);
        let g = gap(rng);
        s.place(rng, g, 0.2, 0.0, &|s, x, y, _| rack(s, [x, y], z, [len, depth, thick], along_y));
    }
    for _ in 0..rng.random_range(1..=2) {
        let (a, b, t) = (rng.random_range(0.8..1.6), rng.random_range(0.8..1.6), rng.random_range(1.0..2.5));
        let (g, yaw) = (gap(rng), rng.random_range(15.0..75.0));
        s.place(rng, g, 0.3, yaw, &|s, x, y, yaw| {
            vec![boxed(s.name("block"), "block", [x, y, t / 2.0], [a, b, t], yaw)]
        });
    }
    s
}

/// A pipe rack: the pipe (a box `size` long, deep and thick, its centre at height `z_m`) on a
/// post at each end and one in the middle of a long one.
fn rack(s: &mut Layout, at: [f64; 2], z_m: f64, size: [f64; 3], along_y: bool) -> Vec<WorldBox> {
    let [len, depth, thick] = size;
    let pipe_size = if along_y { [depth, len, thick] } else { [len, depth, thick] };
    let mut boxes = vec![boxed(s.name("pipe_rack"), "pipe_rack", [at[0], at[1], z_m], pipe_size, 0.0)];
    let post_h = z_m - thick / 2.0;
    let posts = if len > 4.0 { vec![-0.5, 0.0, 0.5] } else { vec![-0.5, 0.5] };
    for f in posts {
        let off = f * (len - 0.2);
        let c = if along_y { [at[0], at[1] + off, post_h / 2.0] } else { [at[0] + off, at[1], post_h / 2.0] };
        boxes.push(boxed(s.name("post"), "post", c, [0.2, 0.2, post_h], 0.0));
    }
    boxes
}

/// An arena (4.5-7 m square, 3 m high) of cardboard boxes and stacks of them.
pub fn arena(rng: &mut ChaCha8Rng) -> Layout {
    let (l, w) = (rng.random_range(4.5..7.0), rng.random_range(4.5..7.0));
    let mut s = Layout::new(Bounds { min: [0.0, 0.0, 0.0], max: [l, w, 3.0] });
    for _ in 0..rng.random_range(4..=7) {
        let (a, b) = (rng.random_range(0.4..0.8), rng.random_range(0.4..0.8));
        let t = rng.random_range(0.4..1.0);
        let stack = rng.random_bool(0.35);
        let top = rng.random_range(0.3..0.6);
        let (g, yaw) = (rng.random_range(1.1..1.6), some_yaw(rng, 0.3));
        s.place(rng, g, 0.1, yaw, &|s, x, y, yaw| {
            let mut boxes = vec![boxed(s.name("box"), "cardboard", [x, y, t / 2.0], [a, b, t], yaw)];
            if stack {
                let (ta, tb) = (a * 0.8, b * 0.8);
                boxes.push(boxed(s.name("box"), "cardboard", [x, y, t + top / 2.0], [ta, tb, top], yaw));
            }
            boxes
        });
    }
    s
}
