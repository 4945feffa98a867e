//! The fiducial dictionaries OpenCV predefines (ArUco 4x4 to 7x7, the original ArUco, AprilTag, ArUco
//! MIP), with OpenCV's ids and bits. The bits are data (`data/aruco/`), written by
//! `scripts/gen-aruco.py` from OpenCV and checked against OpenCV's own dictionaries by the
//! conformance tests; the simulator draws markers from them and the detector decodes with them.

use std::sync::OnceLock;

/// A predefined dictionary, named as in OpenCV (`cv::aruco::PredefinedDictionaryType`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[allow(missing_docs)]
pub enum Predefined {
    Dict4x4_50,
    Dict4x4_100,
    Dict4x4_250,
    Dict4x4_1000,
    Dict5x5_50,
    Dict5x5_100,
    Dict5x5_250,
    Dict5x5_1000,
    Dict6x6_50,
    Dict6x6_100,
    Dict6x6_250,
    Dict6x6_1000,
    Dict7x7_50,
    Dict7x7_100,
    Dict7x7_250,
    Dict7x7_1000,
    ArucoOriginal,
    AprilTag16h5,
    AprilTag25h9,
    AprilTag36h10,
    AprilTag36h11,
    ArucoMip36h12,
}

/// Every predefined dictionary with its OpenCV name.
pub const ALL: [(Predefined, &str); 22] = [
    (Predefined::Dict4x4_50, "DICT_4X4_50"),
    (Predefined::Dict4x4_100, "DICT_4X4_100"),
    (Predefined::Dict4x4_250, "DICT_4X4_250"),
    (Predefined::Dict4x4_1000, "DICT_4X4_1000"),
    (Predefined::Dict5x5_50, "DICT_5X5_50"),
    (Predefined::Dict5x5_100, "DICT_5X5_100"),
    (Predefined::Dict5x5_250, "DICT_5X5_250"),
    (Predefined::Dict5x5_1000, "DICT_5X5_1000"),
    (Predefined::Dict6x6_50, "DICT_6X6_50"),
    (Predefined::Dict6x6_100, "DICT_6X6_100"),
    (Predefined::Dict6x6_250, "DICT_6X6_250"),
    (Predefined::Dict6x6_1000, "DICT_6X6_1000"),
    (Predefined::Dict7x7_50, "DICT_7X7_50"),
    (Predefined::Dict7x7_100, "DICT_7X7_100"),
    (Predefined::Dict7x7_250, "DICT_7X7_250"),
    (Predefined::Dict7x7_1000, "DICT_7X7_1000"),
    (Predefined::ArucoOriginal, "DICT_ARUCO_ORIGINAL"),
    (Predefined::AprilTag16h5, "DICT_APRILTAG_16h5"),
    (Predefined::AprilTag25h9, "DICT_APRILTAG_25h9"),
    (Predefined::AprilTag36h10, "DICT_APRILTAG_36h10"),
    (Predefined::AprilTag36h11, "DICT_APRILTAG_36h11"),
    (Predefined::ArucoMip36h12, "DICT_ARUCO_MIP_36h12"),
];

impl std::str::FromStr for Predefined {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        // OpenCV's name, or without its `DICT_` prefix (`4x4_50`, `apriltag_36h11`).
        ALL.iter()
            .find(|(_, name)| name.eq_ignore_ascii_case(s) || name[5..].eq_ignore_ascii_case(s))
            .map(|(d, _)| *d)
            .ok_or_else(|| format!("unknown dictionary `{s}`; known: {}", ALL.map(|(_, n)| n).join(", ")))
    }
}

impl Predefined {
    /// OpenCV's name.
    pub fn name(self) -> &'static str {
        ALL.iter().find(|(d, _)| *d == self).map_or("?", |(_, n)| n)
    }

    /// The family file holding this dictionary's markers, and how many of them it uses.
    fn source(self) -> (Family, Option<usize>) {
        use Predefined as P;
        let sized = |family, count| (family, Some(count));
        match self {
            P::Dict4x4_50 => sized(Family::Aruco4, 50),
            P::Dict4x4_100 => sized(Family::Aruco4, 100),
            P::Dict4x4_250 => sized(Family::Aruco4, 250),
            P::Dict4x4_1000 => sized(Family::Aruco4, 1000),
            P::Dict5x5_50 => sized(Family::Aruco5, 50),
            P::Dict5x5_100 => sized(Family::Aruco5, 100),
            P::Dict5x5_250 => sized(Family::Aruco5, 250),
            P::Dict5x5_1000 => sized(Family::Aruco5, 1000),
            P::Dict6x6_50 => sized(Family::Aruco6, 50),
            P::Dict6x6_100 => sized(Family::Aruco6, 100),
            P::Dict6x6_250 => sized(Family::Aruco6, 250),
            P::Dict6x6_1000 => sized(Family::Aruco6, 1000),
            P::Dict7x7_50 => sized(Family::Aruco7, 50),
            P::Dict7x7_100 => sized(Family::Aruco7, 100),
            P::Dict7x7_250 => sized(Family::Aruco7, 250),
            P::Dict7x7_1000 => sized(Family::Aruco7, 1000),
            P::ArucoOriginal => (Family::Original, None),
            P::AprilTag16h5 => (Family::April16h5, None),
            P::AprilTag25h9 => (Family::April25h9, None),
            P::AprilTag36h10 => (Family::April36h10, None),
            P::AprilTag36h11 => (Family::April36h11, None),
            P::ArucoMip36h12 => (Family::Mip36h12, None),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Family {
    Aruco4,
    Aruco5,
    Aruco6,
    Aruco7,
    Original,
    April16h5,
    April25h9,
    April36h10,
    April36h11,
    Mip36h12,
}

impl Family {
    fn text(self) -> &'static str {
        match self {
            Self::Aruco4 => include_str!("../../data/aruco/DICT_4X4_1000.txt"),
            Self::Aruco5 => include_str!("../../data/aruco/DICT_5X5_1000.txt"),
            Self::Aruco6 => include_str!("../../data/aruco/DICT_6X6_1000.txt"),
            Self::Aruco7 => include_str!("../../data/aruco/DICT_7X7_1000.txt"),
            Self::Original => include_str!("../../data/aruco/DICT_ARUCO_ORIGINAL.txt"),
            Self::April16h5 => include_str!("../../data/aruco/DICT_APRILTAG_16h5.txt"),
            Self::April25h9 => include_str!("../../data/aruco/DICT_APRILTAG_25h9.txt"),
            Self::April36h10 => include_str!("../../data/aruco/DICT_APRILTAG_36h10.txt"),
            Self::April36h11 => include_str!("../../data/aruco/DICT_APRILTAG_36h11.txt"),
            Self::Mip36h12 => include_str!("../../data/aruco/DICT_ARUCO_MIP_36h12.txt"),
        }
    }
}

/// A dictionary: marker size in cells (without the black border), error-correction capacity, and
/// each marker's bits (row-major from the top-left as printed, bit n*n-1 first; 1 = white, as in
/// OpenCV's `getBitsFromByteList` and `generateImageMarker`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Dictionary {
    /// OpenCV's name.
    pub name: &'static str,
    /// Cells per side of the data area.
    pub marker_size: usize,
    /// Bit errors the dictionary corrects (OpenCV's `maxCorrectionBits`).
    pub max_correction_bits: u32,
    markers: Vec<u64>,
}

/// A malformed data file (never happens with the committed files; a test parses them all).
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
#[error("{name}: line {line}: {reason}")]
pub struct DataError {
    name: &'static str,
    line: usize,
    reason: String,
}

fn parse(name: &'static str, text: &str, count: Option<usize>) -> Result<Dictionary, DataError> {
    let err = |line: usize, reason: &str| DataError { name, line: line + 1, reason: reason.into() };
    let (mut size, mut correction, mut subset_correction) = (None, None, None);
    let mut markers = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            [] => {}
            [w, ..] if w.starts_with('#') => {}
            ["marker_size", n] => size = Some(n.parse::<usize>().map_err(|_| err(i, "bad marker_size"))?),
            ["max_correction_bits", n] => {
                correction = Some(n.parse::<u32>().map_err(|_| err(i, "bad correction"))?);
            }
            ["subset", n, "max_correction_bits", c] => {
                if count == n.parse().ok() {
                    subset_correction = Some(c.parse::<u32>().map_err(|_| err(i, "bad correction"))?);
                }
            }
            [hex] => markers.push(u64::from_str_radix(hex, 16).map_err(|_| err(i, "bad marker"))?),
            _ => return Err(err(i, "unexpected line")),
        }
    }
    let marker_size = size.ok_or_else(|| err(0, "no marker_size"))?;
    if !(3..=8).contains(&marker_size) {
        return Err(err(0, "marker_size outside 3..=8"));
    }
    if let Some(n) = count {
        if n > markers.len() {
            return Err(err(0, "fewer markers than the dictionary needs"));
        }
        markers.truncate(n);
    }
    Ok(Dictionary {
        name,
        marker_size,
        max_correction_bits: subset_correction
            .or(correction)
            .ok_or_else(|| err(0, "no max_correction_bits"))?,
        markers,
    })
}

impl Dictionary {
    /// A predefined dictionary (parsed once, then shared).
    pub fn predefined(which: Predefined) -> &'static Dictionary {
        static CACHE: OnceLock<Vec<Dictionary>> = OnceLock::new();
        let all = CACHE.get_or_init(|| {
            ALL.iter()
                .map(|(d, name)| {
                    let (family, count) = d.source();
                    // The committed files parse (tested); a failure here is a build defect.
                    parse(name, family.text(), count)
                        .unwrap_or_else(|e| panic!("corrupt dictionary data: {e}"))
                })
                .collect()
        });
        let index = ALL.iter().position(|(d, _)| *d == which).unwrap_or(0);
        &all[index]
    }

    /// Number of markers.
    pub fn len(&self) -> usize {
        self.markers.len()
    }

    /// True if empty (never for a predefined one).
    pub fn is_empty(&self) -> bool {
        self.markers.is_empty()
    }

    /// Bits of marker `id` as a packed integer (see the type's docs), `None` past the end.
    pub fn code(&self, id: u32) -> Option<u64> {
        self.markers.get(id as usize).copied()
    }

    /// Whether data cell (`row`, `col`) of marker `id` is white, counted from the top-left as
    /// printed, `None` for an unknown id or a cell outside the data area.
    pub fn cell(&self, id: u32, row: usize, col: usize) -> Option<bool> {
        let n = self.marker_size;
        if row >= n || col >= n {
            return None;
        }
        let code = self.code(id)?;
        Some(code >> (n * n - 1 - (row * n + col)) & 1 == 1)
    }

    /// Whether cell (`row`, `col`) of the printed marker, black border included ((n+2) x (n+2)
    /// cells), is white.
    pub fn printed_cell(&self, id: u32, row: usize, col: usize) -> Option<bool> {
        let n = self.marker_size;
        if row > n + 1 || col > n + 1 {
            return None;
        }
        if row == 0 || col == 0 || row == n + 1 || col == n + 1 {
            return self.code(id).map(|_| false);
        }
        self.cell(id, row - 1, col - 1)
    }
}

/// `code` (`n` x `n` bits in the dictionary's layout) turned clockwise by 0, 1, 2 and 3 quarter
/// turns.
pub fn rotations(code: u64, n: usize) -> [u64; 4] {
    let turn = |b: u64| {
        (0..n * n).fold(0u64, |out, i| {
            // Clockwise: new (r, c) holds old (n - 1 - c, r).
            let (r, c) = (i / n, i % n);
            out << 1 | (b >> (n * n - 1 - ((n - 1 - c) * n + r)) & 1)
        })
    };
    let once = turn(code);
    let twice = turn(once);
    [code, once, twice, turn(twice)]
}

impl Dictionary {
    /// The fewest bits by which `code` differs from any marker of the dictionary, in any rotation.
    pub fn distance(&self, code: u64) -> u32 {
        let turned = rotations(code, self.marker_size);
        self.markers.iter().flat_map(|m| turned.map(|t| (t ^ m).count_ones())).min().unwrap_or(u32::MAX)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quarter_turns_turn_the_grid_clockwise() {
        // 2x2: [[a, b], [c, d]] turned clockwise is [[c, a], [d, b]].
        assert_eq!(rotations(0b1000, 2), [0b1000, 0b0100, 0b0001, 0b0010]);
        let d = Dictionary::predefined(Predefined::Dict4x4_50);
        let code = d.code(7).unwrap();
        assert_eq!(rotations(rotations(code, 4)[3], 4)[1], code, "four turns are none");
        assert_eq!(d.distance(rotations(code, 4)[2]), 0);
        assert_eq!(d.distance(code ^ 1), 1);
    }

    #[test]
    fn every_dictionary_parses_with_opencv_sizes() {
        let sizes = [(Predefined::Dict4x4_50, 4, 50, 1), (Predefined::Dict4x4_1000, 4, 1000, 0)];
        for (d, n, len, correction) in sizes {
            let dict = Dictionary::predefined(d);
            assert_eq!(
                (dict.marker_size, dict.len(), dict.max_correction_bits),
                (n, len, correction),
                "{}",
                dict.name
            );
        }
        for (d, name) in ALL {
            let dict = Dictionary::predefined(d);
            assert_eq!(dict.name, name);
            assert!(!dict.is_empty());
            assert_eq!(name.parse::<Predefined>(), Ok(d));
            assert_eq!(name[5..].to_lowercase().parse::<Predefined>(), Ok(d));
        }
        assert_eq!(Dictionary::predefined(Predefined::ArucoOriginal).len(), 1024);
        assert_eq!(Dictionary::predefined(Predefined::AprilTag36h11).len(), 587);
        assert!("DICT_9X9".parse::<Predefined>().unwrap_err().contains("DICT_4X4_50"));
    }

    #[test]
    fn marker_0_of_4x4_50_is_opencvs() {
        // cv2.aruco.Dictionary.getBitsFromByteList(DICT_4X4_50.bytesList[0:1], 4); 1 = white.
        let expected = [[1, 0, 1, 1], [0, 1, 0, 1], [0, 0, 1, 1], [0, 0, 1, 0]];
        let d = Dictionary::predefined(Predefined::Dict4x4_50);
        for (r, row) in expected.iter().enumerate() {
            for (c, &bit) in row.iter().enumerate() {
                assert_eq!(d.cell(0, r, c), Some(bit == 1), "cell ({r}, {c})");
            }
        }
        assert_eq!(d.printed_cell(0, 0, 3), Some(false), "black border");
        assert_eq!(d.printed_cell(0, 1, 1), Some(true));
        assert_eq!(d.printed_cell(0, 1, 2), Some(false));
        assert_eq!(d.cell(50, 0, 0), None);
        assert_eq!(d.cell(0, 4, 0), None);
    }

    #[test]
    fn corrupt_data_is_an_error_with_the_line() {
        let e = parse("X", "marker_size 4\nmax_correction_bits 1\nzz\n", None).unwrap_err();
        assert_eq!(e.to_string(), "X: line 3: bad marker");
        assert!(parse("X", "max_correction_bits 1\n", None).is_err());
        assert!(parse("X", "marker_size 4\nmax_correction_bits 1\nab\n", Some(2)).is_err());
    }
}
