//! Sub-pixel corners by edge fitting (as AprilTag refines its quads): along each side, the
//! strongest dark-to-bright step across the side is located to a fraction of a pixel; a line is
//! fitted through those points by total least squares, weighted by the step's strength; adjacent
//! lines meet at the corners. Blur spreads a step symmetrically, so the fitted edge stays put.

use super::image::GrayImage;
use super::quad::Quad;

/// Profile sample spacing across an edge, px.
const PROFILE_STEP_PX: f32 = 0.25;

/// A line `n . p = d` with unit normal `n` pointing out of the marker.
#[derive(Debug, Clone, Copy)]
struct Line {
    n: [f32; 2],
    d: f32,
}

fn intersect(a: Line, b: Line) -> Option<[f32; 2]> {
    let det = a.n[0] * b.n[1] - a.n[1] * b.n[0];
    if det.abs() < 1e-6 {
        return None;
    }
    Some([(a.d * b.n[1] - b.d * a.n[1]) / det, (a.n[0] * b.d - b.n[0] * a.d) / det])
}

/// The edge along the side from `a` to `b` (quad clockwise on screen, so the marker is on the
/// right), searched within `reach` px of the current side.
fn fit_edge(image: &GrayImage, a: [f32; 2], b: [f32; 2], reach: f32) -> Option<Line> {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len = (dx * dx + dy * dy).sqrt();
    if len < 2.0 {
        return None;
    }
    let (tx, ty) = (dx / len, dy / len);
    let normal = [ty, -tx]; // outward
    let count = ((len / 1.0) as usize).clamp(4, 96);
    let steps = (reach / PROFILE_STEP_PX).ceil() as i32;
    let mut profile = Vec::with_capacity(2 * steps as usize + 3);
    // Weighted points on the edge.
    let mut points: Vec<([f32; 2], f32)> = Vec::with_capacity(count);
    for k in 0..count {
        // Keep clear of the corners, where the neighbouring side's edge interferes.
        let t = 0.12 + 0.76 * (k as f32 + 0.5) / count as f32;
        let base = [a[0] + dx * t, a[1] + dy * t];
        profile.clear();
        profile.extend((-steps - 1..=steps + 1).map(|i| {
            let o = i as f32 * PROFILE_STEP_PX;
            image.sample(base[0] + normal[0] * o, base[1] + normal[1] * o)
        }));
        // Central differences; the strongest brightening going outwards.
        let grad = |i: usize| profile[i + 1] - profile[i - 1];
        let Some((best, g)) = (1..profile.len() - 1).map(|i| (i, grad(i))).max_by(|x, y| x.1.total_cmp(&y.1))
        else {
            continue;
        };
        if g <= 0.0 || best == 1 || best == profile.len() - 2 {
            continue; // no step, or it lies beyond the search window
        }
        // The edge is where the profile crosses halfway between its dark (inside) and bright
        // (outside) levels, next to the steepest point: exact for a sharp edge sampled bilinearly
        // (where the gradient's peak is a flat plateau a pixel wide) and for a symmetric blur.
        let dark = profile[..=best].iter().copied().fold(f32::INFINITY, f32::min);
        let bright = profile[best..].iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let mid = f32::midpoint(dark, bright);
        let crossing = (0..profile.len() - 1)
            .filter(|&i| profile[i] <= mid && profile[i + 1] > mid)
            .min_by_key(|&i| i.abs_diff(best));
        let Some(i) = crossing else { continue };
        let frac = (mid - profile[i]) / (profile[i + 1] - profile[i]);
        let o = (i as f32 + frac - 1.0 - steps as f32) * PROFILE_STEP_PX;
        points.push(([base[0] + normal[0] * o, base[1] + normal[1] * o], g));
    }
    if points.len() < 3 {
        return None;
    }
    // Discard weak steps (clutter crossing the profile), then the weighted total least squares.
    let strongest = points.iter().map(|p| p.1).fold(0.0, f32::max);
    points.retain(|p| p.1 >= 0.3 * strongest);
    let w: f32 = points.iter().map(|p| p.1).sum();
    let (mx, my) = points.iter().fold((0.0, 0.0), |acc, (p, g)| (acc.0 + p[0] * g, acc.1 + p[1] * g));
    let (mx, my) = (mx / w, my / w);
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for (p, g) in &points {
        let (x, y) = (p[0] - mx, p[1] - my);
        sxx += g * x * x;
        sxy += g * x * y;
        syy += g * y * y;
    }
    // The line's direction is the covariance's major axis; its normal the minor one.
    let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let mut n = [-angle.sin(), angle.cos()];
    if n[0] * normal[0] + n[1] * normal[1] < 0.0 {
        n = [-n[0], -n[1]];
    }
    Some(Line { n, d: n[0] * mx + n[1] * my })
}

/// Refines `quad`'s corners on `image` for a marker of `cells` cells per side (border included).
/// `None` when an edge cannot be fitted or a corner would move implausibly far.
pub fn refine_corners(image: &GrayImage, quad: &Quad, cells: usize) -> Option<Quad> {
    let side = |i: usize| {
        let (p, q) = (quad[i], quad[(i + 1) % 4]);
        ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt()
    };
    let cell_px = (0..4).map(side).fold(f32::INFINITY, f32::min) / cells as f32;
    let max_move = (0.5 * cell_px).max(1.5);
    let mut current = *quad;
    // A wide search first, then a narrow one around the fitted edges.
    for reach in [(0.7 * cell_px).clamp(1.25, 3.0), (0.4 * cell_px).clamp(0.75, 1.25)] {
        let lines: Option<Vec<Line>> =
            (0..4).map(|i| fit_edge(image, current[i], current[(i + 1) % 4], reach)).collect();
        let lines = lines?;
        let mut next = current;
        for (i, corner) in next.iter_mut().enumerate() {
            *corner = intersect(lines[(i + 3) % 4], lines[i])?;
        }
        current = next;
    }
    let moved =
        |i: usize| ((current[i][0] - quad[i][0]).powi(2) + (current[i][1] - quad[i][1]).powi(2)).sqrt();
    (0..4).all(|i| moved(i) <= max_move).then_some(current)
}
