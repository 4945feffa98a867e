//! PCL's point cloud files (`.pcd`, version 0.7), ASCII or binary, as scans for the map: points in
//! the sensor frame and `VIEWPOINT` the sensor's pose in the world (translation, then quaternion w x
//! y z), as PCL writes them. `binary_compressed` is refused with a clear error.

use std::io::{self, BufRead, Write};

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion};

/// A scan read from a PCD file.
#[derive(Debug, Clone, PartialEq)]
pub struct Scan {
    /// The sensor's pose in the world (`VIEWPOINT`).
    pub world_from_sensor: Isometry3<f64>,
    /// Points in the sensor frame, m. An unorganized cloud's NaN points are dropped (as PCL's
    /// "dense" filtering does); an organized one keeps them, in their pixels.
    pub points: Vec<Point3<f32>>,
    /// An organized cloud's width (PCL: `HEIGHT` above 1): `points` are an image's pixels row by
    /// row, NaN where a pixel has no reading (`OccupancyMap::insert_image`).
    pub width: Option<usize>,
}

impl Scan {
    /// The sensor origin and the points, both in the world frame.
    pub fn in_world(&self) -> (Point3<f32>, Vec<Point3<f32>>) {
        let t = self.world_from_sensor.cast::<f32>();
        (Point3::from(t.translation.vector), self.points.iter().map(|p| t * p).collect())
    }

    /// Inserts the scan into `map`, keeping an organized cloud's layout.
    pub fn insert_into(&self, map: &mut super::OccupancyMap) -> super::MapDelta {
        let (origin, points) = self.in_world();
        match self.width {
            Some(width) => map.insert_image(&origin, &points, width),
            None => map.insert_scan(&origin, &points),
        }
    }
}

/// A PCD file that cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum PcdError {
    /// I/O.
    #[error("{0}")]
    Io(#[from] io::Error),
    /// Not a PCD file this reader takes.
    #[error("{0}")]
    Format(String),
}

fn bad(msg: impl Into<String>) -> PcdError {
    PcdError::Format(msg.into())
}

#[derive(Debug, Default)]
struct Header {
    fields: Vec<String>,
    sizes: Vec<usize>,
    types: Vec<char>,
    counts: Vec<usize>,
    points: Option<usize>,
    width: Option<usize>,
    height: Option<usize>,
    viewpoint: Option<[f64; 7]>,
    data: String,
}

fn numbers<T: std::str::FromStr>(key: &str, rest: &[&str]) -> Result<Vec<T>, PcdError> {
    rest.iter().map(|v| v.parse::<T>().map_err(|_| bad(format!("{key}: {v:?} is not a number")))).collect()
}

fn header(input: &mut impl BufRead) -> Result<Header, PcdError> {
    let mut h = Header::default();
    let mut line = String::new();
    loop {
        line.clear();
        if input.read_line(&mut line)? == 0 {
            return Err(bad("the header ends without a DATA line"));
        }
        let words: Vec<&str> = line.split_whitespace().collect();
        let Some((&key, rest)) = words.split_first() else { continue };
        match key {
            k if k.starts_with('#') => {}
            "VERSION" => {}
            "WIDTH" => h.width = numbers::<usize>(key, rest)?.first().copied(),
            "HEIGHT" => h.height = numbers::<usize>(key, rest)?.first().copied(),
            "FIELDS" => h.fields = rest.iter().map(|s| (*s).to_string()).collect(),
            "SIZE" => h.sizes = numbers(key, rest)?,
            "COUNT" => h.counts = numbers(key, rest)?,
            "TYPE" => h.types = rest.iter().map(|s| s.chars().next().unwrap_or('?')).collect(),
            "POINTS" => h.points = numbers::<usize>(key, rest)?.first().copied(),
            "VIEWPOINT" => {
                let v: Vec<f64> = numbers(key, rest)?;
                h.viewpoint = Some(v.try_into().map_err(|_| bad("VIEWPOINT needs 7 numbers"))?);
            }
            "DATA" => {
                h.data = rest.first().copied().unwrap_or("").to_string();
                return Ok(h);
            }
            other => return Err(bad(format!("unknown header line {other:?}"))),
        }
    }
}

/// Reads a PCD scan.
pub fn read(input: &mut impl BufRead) -> Result<Scan, PcdError> {
    let h = header(input)?;
    let n_fields = h.fields.len();
    let counts = if h.counts.is_empty() { vec![1; n_fields] } else { h.counts.clone() };
    if h.sizes.len() != n_fields || h.types.len() != n_fields || counts.len() != n_fields {
        return Err(bad("FIELDS, SIZE, TYPE and COUNT disagree in length"));
    }
    let column = |name: &str| -> Result<usize, PcdError> {
        let i = h.fields.iter().position(|f| f == name).ok_or_else(|| bad(format!("no field {name}")))?;
        if h.types[i] != 'F' || h.sizes[i] != 4 || counts[i] != 1 {
            return Err(bad(format!("field {name} must be one float32 (TYPE F, SIZE 4)")));
        }
        Ok(i)
    };
    let xyz = [column("x")?, column("y")?, column("z")?];
    let n = h.points.ok_or_else(|| bad("no POINTS line"))?;
    let v = h.viewpoint.unwrap_or([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
    let rotation = UnitQuaternion::try_new(Quaternion::new(v[3], v[4], v[5], v[6]), 1e-9)
        .ok_or_else(|| bad("VIEWPOINT quaternion is zero"))?;
    let world_from_sensor = Isometry3::from_parts(Translation3::new(v[0], v[1], v[2]), rotation);
    let mut points = Vec::with_capacity(n.min(1 << 20));
    match h.data.as_str() {
        "ascii" => {
            let mut line = String::new();
            while points.len() < n {
                line.clear();
                if input.read_line(&mut line)? == 0 {
                    return Err(bad(format!("{} points of {n} before the end", points.len())));
                }
                let values: Vec<&str> = line.split_whitespace().collect();
                if values.is_empty() {
                    continue;
                }
                let column_of = |field: usize| counts[..field].iter().sum::<usize>();
                let get = |field: usize| -> Result<f32, PcdError> {
                    let s = values
                        .get(column_of(field))
                        .ok_or_else(|| bad(format!("point {}: too few values", points.len())))?;
                    s.parse::<f32>()
                        .map_err(|_| bad(format!("point {}: {s:?} is not a number", points.len())))
                };
                points.push(Point3::new(get(xyz[0])?, get(xyz[1])?, get(xyz[2])?));
            }
        }
        "binary" => {
            let offsets: Vec<usize> = (0..n_fields)
                .scan(0, |at, i| {
                    let o = *at;
                    *at += h.sizes[i] * counts[i];
                    Some(o)
                })
                .collect();
            let stride: usize = (0..n_fields).map(|i| h.sizes[i] * counts[i]).sum();
            let mut record = vec![0u8; stride];
            for k in 0..n {
                input
                    .read_exact(&mut record)
                    .map_err(|_| bad(format!("{k} points of {n} before the end")))?;
                let f = |i: usize| {
                    let o = offsets[i];
                    f32::from_le_bytes([record[o], record[o + 1], record[o + 2], record[o + 3]])
                };
                points.push(Point3::new(f(xyz[0]), f(xyz[1]), f(xyz[2])));
            }
        }
        "binary_compressed" => {
            return Err(bad("DATA binary_compressed is not supported; save as binary or ascii"));
        }
        other => return Err(bad(format!("unknown DATA {other:?}"))),
    }
    // Organized: an image's pixels, kept in place (PCL's HEIGHT > 1, WIDTH x HEIGHT points).
    let width = match (h.width, h.height) {
        (Some(w), Some(rows)) if rows > 1 && w.checked_mul(rows) == Some(n) => Some(w),
        _ => None,
    };
    if width.is_some() {
        // An infinite coordinate is no reading either.
        for p in &mut points {
            if !p.coords.iter().all(|c| c.is_finite()) {
                *p = Point3::new(f32::NAN, f32::NAN, f32::NAN);
            }
        }
    } else {
        points.retain(|p| p.coords.iter().all(|c| c.is_finite()));
    }
    Ok(Scan { world_from_sensor, points, width })
}

/// Writes a binary PCD scan (x y z float32, `VIEWPOINT` from the pose; organized with `width`).
pub fn write(scan: &Scan, out: &mut impl Write) -> io::Result<()> {
    let t = scan.world_from_sensor.translation.vector;
    let q = scan.world_from_sensor.rotation.quaternion();
    let n = scan.points.len();
    let (width, height) = match scan.width {
        Some(w) if w > 0 && n.is_multiple_of(w) => (w, n / w),
        _ => (n, 1),
    };
    write!(
        out,
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {width}\nHEIGHT {height}\nVIEWPOINT {} {} {} {} {} {} {}\nPOINTS {n}\nDATA binary\n",
        t.x, t.y, t.z, q.w, q.i, q.j, q.k
    )?;
    for p in &scan.points {
        for c in [p.x, p.y, p.z] {
            out.write_all(&c.to_le_bytes())?;
        }
    }
    Ok(())
}
