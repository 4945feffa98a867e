//! Scans that keep their depth image's layout (`OccupancyMap::insert_image`): a ray's neighbours in
//! the image say how far back from its end it must walk before the rays beside it surround it.
//!
//! A ray walked back from its end may stop once it has run `merge_run_voxels` through space other
//! rays freed (`marks::MergingWalk`), but that is only safe where rays lie on every side of it.
//! Beside an occluding silhouette, a hole in the image or the image's border, the ray is alone on
//! one side until it is nearer than its nearest neighbour's end: the voxels it grazes there are
//! freed by no other ray. So it may not stop before it has come that near (its guard), and
//! elsewhere the run can be short.

use nalgebra::Point3;

/// A pixel's squared range as the guards take it: `d_sq` (the squared distance of its point from
/// the origin, summed in `f32`), cut at `limit_sq` (a ray beyond the range is cut there), 0 for a
/// pixel without a reading (NaN).
#[inline]
pub fn pixel_range_sq(d_sq: f32, limit_sq: f32) -> f32 {
    // NaN fails the test.
    if d_sq >= 0.0 { lesser(d_sq, limit_sq) } else { 0.0 }
}

/// The smaller of two numbers that are not NaN (one instruction, where `f32::min` needs more).
#[inline]
fn lesser(a: f32, b: f32) -> f32 {
    if a < b { a } else { b }
}

/// The guard of each ray to walk (`ends`, from the pixels `pixels` of an image `width` wide whose
/// squared ranges are `ranges_sq`, `pixel_range_sq`): how many voxels its walk back takes before
/// its end is as near as the nearest of its eight neighbours' (a pixel on the image's border has
/// neighbours outside it, at 0: its ray walks to the origin before it may stop).
pub fn guards(
    origin: &Point3<f32>,
    ends: &[Point3<f32>],
    pixels: &[u32],
    ranges_sq: &[f32],
    width: usize,
    resolution_m: f64,
    out: &mut Vec<u32>,
) {
    out.clear();
    let height = ranges_sq.len().checked_div(width).unwrap_or(0);
    let per_m = (1.0 / resolution_m) as f32;
    out.extend(ends.iter().zip(pixels).map(|(end, &pixel)| {
        let i = pixel as usize;
        let (row, col) = (i / width, i % width);
        let inside = row > 0 && row + 1 < height && col > 0 && col + 1 < width;
        let nearest_sq = if inside {
            let three = |at: usize| {
                let r = &ranges_sq[at - 1..=at + 1];
                lesser(lesser(r[0], r[1]), r[2])
            };
            lesser(lesser(three(i - width), three(i)), three(i + width))
        } else {
            0.0
        };
        let own_sq = ranges_sq[i];
        if nearest_sq >= own_sq {
            return 0;
        }
        // A walk along the unit direction `d` crosses `|d|_1 / resolution` voxels per metre.
        let d = end - origin;
        let crossings_per_m = (d.x.abs() + d.y.abs() + d.z.abs()) / d.norm() * per_m;
        let guard = (own_sq.sqrt() - nearest_sq.sqrt()) * crossings_per_m;
        // NaN (an end at the origin) and anything below a voxel: no guard.
        if guard >= 1.0 { guard as u32 } else { 0 }
    }));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ray_beside_a_nearer_one_or_the_border_walks_back_to_its_range() {
        // A 3x3 image seen from the origin along x: all at 5 m but the centre's right-hand
        // neighbour at 2 m, and the centre's own ray.
        let origin = Point3::origin();
        let mut points = vec![Point3::new(5.0f32, 0.0, 0.0); 9];
        points[5] = Point3::new(2.0, 0.0, 0.0);
        points[7] = Point3::new(f32::NAN, 0.0, 0.0);
        let ranges_sq = |points: &[Point3<f32>]| -> Vec<f32> {
            points.iter().map(|p| pixel_range_sq((p - origin).norm_squared(), 64.0)).collect()
        };
        let ranges = ranges_sq(&points);
        assert_eq!(ranges[5], 4.0);
        assert_eq!(ranges[7], 0.0, "no reading");
        let ends = [points[4], points[4], points[5]];
        let mut out = Vec::new();
        guards(&origin, &ends, &[4, 0, 5], &ranges, 3, 0.1, &mut out);
        // The centre: beside the hole at pixel 7, so to the origin (50 voxels along x). The corner
        // pixel 0 and pixel 5 (the nearest of all): at the border.
        assert_eq!(out, vec![50, 50, 20]);
        // A full 3x3 of equal ranges inside a larger image: the centre needs no guard.
        let points = vec![Point3::new(5.0f32, 0.0, 0.0); 25];
        guards(&origin, &[points[12]], &[12], &ranges_sq(&points), 5, 0.1, &mut out);
        assert_eq!(out, vec![0]);
        // Beyond the range: ranges are cut there.
        assert_eq!(ranges_sq(&[Point3::new(20.0, 0.0, 0.0)]), vec![64.0]);
    }
}
