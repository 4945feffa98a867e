//! The detection pipeline: grey image -> adaptive thresholds at several window sizes -> outer
//! borders -> convex quadrilaterals -> cells -> dictionary match -> duplicates removed -> corners
//! refined by edge fitting. Parameters keep OpenCV's names and defaults.

use super::contour::{Borders, Tracer};
use super::decode::{DecodeParams, sample_cells};
use super::dictionary::Dictionary;
use super::image::GrayImage;
use super::quad::{Quad, QuadFilter, expand};
use super::refine::refine_corners;
use super::threshold::Integral;

/// Detector settings; the defaults are OpenCV's `DetectorParameters` defaults but for the
/// threshold windows.
#[derive(Debug, Clone, PartialEq)]
pub struct DetectorParams {
    /// Smallest adaptive-threshold window, px.
    pub adaptive_thresh_win_size_min: usize,
    /// Largest adaptive-threshold window, px.
    pub adaptive_thresh_win_size_max: usize,
    /// Window size step, px.
    pub adaptive_thresh_win_size_step: usize,
    /// How much darker than its window's mean a pixel must be.
    pub adaptive_thresh_constant: u8,
    /// Shortest border, as a fraction of the image's larger side.
    pub min_marker_perimeter_rate: f32,
    /// Longest border, as a fraction of the image's larger side.
    pub max_marker_perimeter_rate: f32,
    /// Longest border as a multiple of its region's bounding-box perimeter (not in OpenCV): a
    /// quadrilateral's outline is no longer than its box's but for edge noise, a noise region's
    /// full of inlets is much longer, and its trace stops there.
    pub max_border_to_box_ratio: f32,
    /// Polygon and shape filters.
    pub quad: QuadFilter,
    /// Cell reading and matching.
    pub decode: DecodeParams,
    /// Sub-pixel corners by edge fitting.
    pub refine_corners: bool,
}

impl Default for DetectorParams {
    fn default() -> Self {
        Self {
            // OpenCV thresholds at 3, 13 and 23 px. On aruco-bench, 7 and 23 find all but one in
            // 500 of the markers those three find, in 30% less time: window 3 mostly adds noise.
            adaptive_thresh_win_size_min: 7,
            adaptive_thresh_win_size_max: 23,
            adaptive_thresh_win_size_step: 16,
            adaptive_thresh_constant: 7,
            min_marker_perimeter_rate: 0.03,
            max_marker_perimeter_rate: 4.0,
            // The markers of aruco-bench (noise, blur and tilt included) reach 1.04.
            max_border_to_box_ratio: 1.5,
            quad: QuadFilter {
                approx_rate: 0.03,
                min_corner_distance_rate: 0.05,
                min_distance_to_border_px: 3.0,
            },
            decode: DecodeParams {
                min_otsu_std_dev: 5.0,
                max_erroneous_bits_in_border_rate: 0.35,
                error_correction_rate: 0.6,
                max_corrected_bit_confidence: 0.5,
            },
            refine_corners: true,
        }
    }
}

impl DetectorParams {
    /// The threshold window sizes, smallest first (odd, at least 3).
    pub fn windows(&self) -> Vec<usize> {
        let step = self.adaptive_thresh_win_size_step.max(1);
        (self.adaptive_thresh_win_size_min.max(3)..=self.adaptive_thresh_win_size_max.max(3))
            .step_by(step)
            .map(|w| w | 1)
            .collect()
    }
}

/// A detected marker.
#[derive(Debug, Clone, PartialEq)]
pub struct Marker {
    /// Dictionary id.
    pub id: u32,
    /// Corners TL, TR, BR, BL of the black square as printed, px (pixel centres at integers).
    pub corners: [[f64; 2]; 4],
    /// Bits corrected when matching.
    pub hamming: u32,
    /// How many more bits the read is from any other id ([`super::decode::Decoded::margin_bits`]).
    pub margin_bits: u32,
}

/// A marker detector for one dictionary, keeping its buffers between frames.
#[derive(Debug, Clone)]
pub struct Detector {
    dictionary: &'static Dictionary,
    params: DetectorParams,
    tracer: Option<Tracer>,
    size: (usize, usize),
    borders: Borders,
    integral: Integral,
}

struct Found {
    quad: Quad,
    id: u32,
    hamming: u32,
    margin_bits: u32,
    perimeter: f32,
}

fn centroid(q: &Quad) -> [f32; 2] {
    let s = q.iter().fold([0.0, 0.0], |a, p| [a[0] + p[0], a[1] + p[1]]);
    [s[0] / 4.0, s[1] / 4.0]
}

fn perimeter(q: &Quad) -> f32 {
    (0..4)
        .map(|i| ((q[i][0] - q[(i + 1) % 4][0]).powi(2) + (q[i][1] - q[(i + 1) % 4][1]).powi(2)).sqrt())
        .sum()
}

/// Whether `p` lies inside the clockwise quad `q`.
fn contains(q: &Quad, p: [f32; 2]) -> bool {
    (0..4).all(|i| {
        let (a, b) = (q[i], q[(i + 1) % 4]);
        (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) >= 0.0
    })
}

impl Detector {
    /// The refined corners of `found`, if the cells read through them still give its id: a quad
    /// that only matched because it straddled the cells of something else (a decoy) does not.
    /// Without a refinement the first reading stands.
    fn verified_refinement(&self, image: &GrayImage, found: &Found) -> Option<Quad> {
        let cells = self.dictionary.marker_size + 2;
        let Some(refined) = refine_corners(image, &found.quad, cells) else { return Some(found.quad) };
        let again = sample_cells(image, &refined, cells, self.params.decode.min_otsu_std_dev)?
            .identify(self.dictionary, &self.params.decode)?;
        (again.id == found.id && again.rotation == 0).then_some(refined)
    }

    /// A detector for `dictionary`.
    pub fn new(dictionary: &'static Dictionary, params: DetectorParams) -> Self {
        Self {
            dictionary,
            params,
            tracer: None,
            size: (0, 0),
            borders: Borders::default(),
            integral: Integral::default(),
        }
    }

    /// The dictionary searched.
    pub fn dictionary(&self) -> &'static Dictionary {
        self.dictionary
    }

    /// The markers in `image`, at most one per place, in no particular order.
    pub fn detect(&mut self, image: &GrayImage) -> Vec<Marker> {
        let (w, h) = (image.width, image.height);
        if w < 8 || h < 8 || image.data.len() < w * h {
            return Vec::new();
        }
        if self.size != (w, h) || self.tracer.is_none() {
            self.tracer = Some(Tracer::new(w, h));
            self.size = (w, h);
        }
        self.integral.rebuild(image);
        let longest = w.max(h) as f32;
        let min_len = (self.params.min_marker_perimeter_rate * longest) as usize;
        let max_len = (self.params.max_marker_perimeter_rate * longest) as usize;
        let cells = self.dictionary.marker_size + 2;
        let mut found: Vec<Found> = Vec::new();
        let Some(tracer) = self.tracer.as_mut() else { return Vec::new() };
        for window in self.params.windows() {
            self.integral.threshold_into(
                image,
                window,
                self.params.adaptive_thresh_constant,
                tracer.labels_mut(),
            );
            self.borders.clear();
            tracer.outer_borders(
                min_len.max(4),
                max_len,
                self.params.max_border_to_box_ratio,
                &mut self.borders,
            );
            for border in self.borders.iter() {
                let Some(quad) = self.params.quad.candidate(border, w, h) else { continue };
                let quad = expand(&quad, 0.5);
                let Some(decoded) = sample_cells(image, &quad, cells, self.params.decode.min_otsu_std_dev)
                    .and_then(|c| c.identify(self.dictionary, &self.params.decode))
                else {
                    continue;
                };
                let r = decoded.rotation;
                let oriented = [quad[r % 4], quad[(r + 1) % 4], quad[(r + 2) % 4], quad[(r + 3) % 4]];
                found.push(Found {
                    quad: oriented,
                    id: decoded.id,
                    hamming: decoded.hamming,
                    margin_bits: decoded.margin_bits,
                    perimeter: perimeter(&quad),
                });
            }
        }
        // One marker per place: the same marker found at several window sizes, or a quad inside
        // another marker's; keep the fewest corrected bits, then the larger outline.
        found.sort_by(|a, b| a.hamming.cmp(&b.hamming).then(b.perimeter.total_cmp(&a.perimeter)));
        let mut kept: Vec<Found> = Vec::new();
        for f in found {
            let c = centroid(&f.quad);
            if !kept.iter().any(|k| contains(&k.quad, c) || contains(&f.quad, centroid(&k.quad))) {
                kept.push(f);
            }
        }
        kept.into_iter()
            .filter_map(|f| {
                let quad = if self.params.refine_corners {
                    self.verified_refinement(image, &f)
                } else {
                    Some(f.quad)
                };
                Some(Marker {
                    id: f.id,
                    corners: quad?.map(|p| [f64::from(p[0]), f64::from(p[1])]),
                    hamming: f.hamming,
                    margin_bits: f.margin_bits,
                })
            })
            .collect()
    }
}
