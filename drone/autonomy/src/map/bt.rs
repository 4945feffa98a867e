//! OctoMap's binary tree format (`.bt`, `OcTree::writeBinary`): octovis, `octomap_server` and the
//! OctoMap libraries open it.
//!
//! The file is a text header (`id OcTree`, `size` = node count, `res`, `data`) and then the tree
//! depth first from the root of OctoMap's 16-level tree: per node two bytes, two bits per child (00
//! none, 01 occupied leaf, 10 free leaf, 11 inner), then the inner children in order. Only the
//! classification is stored (OctoMap reads leaves back at its clamps). A subtree whose voxels are
//! all known and alike is written as one leaf, as OctoMap's pruning does. Child `i` of a node holds
//! x bit `i & 1`, y bit `i & 2`, z bit `i & 4` of the key at that level.

use std::io::{self, BufRead, Read, Write};

use super::key::OCTOMAP_KEY_OFFSET;
use super::{MapParams, Occupancy, OccupancyMap, VoxelKey};

/// OctoMap's tree depth.
const TREE_DEPTH: u32 = 16;
/// The first line of every `.bt` file.
const HEADER: &str = "# Octomap OcTree binary file";
/// Expanding pruned leaves beyond this many voxels is refused (a map this tool cannot hold).
const MAX_VOXELS_READ: u64 = 1 << 27;

/// A `.bt` file that cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum BtError {
    /// I/O.
    #[error("{0}")]
    Io(#[from] io::Error),
    /// Not what OctoMap writes.
    #[error("not an OctoMap .bt file: {0}")]
    Format(String),
}

/// Morton code of an OctoMap key (x in bit 0 of each triple).
fn morton(key: &VoxelKey) -> u64 {
    let mut m = 0u64;
    for bit in 0..TREE_DEPTH {
        for (axis, k) in key.iter().enumerate() {
            let octo = (k + OCTOMAP_KEY_OFFSET) as u64;
            m |= ((octo >> bit) & 1) << (3 * bit + axis as u32);
        }
    }
    m
}

fn unmorton(m: u64) -> VoxelKey {
    let mut key = [0i32; 3];
    for bit in 0..TREE_DEPTH {
        for (axis, k) in key.iter_mut().enumerate() {
            *k |= (((m >> (3 * bit + axis as u32)) & 1) as i32) << bit;
        }
    }
    key.map(|k| k - OCTOMAP_KEY_OFFSET)
}

/// The known voxels sorted by Morton code, with a running count of the occupied ones.
struct Sorted {
    codes: Vec<u64>,
    /// `occupied_before[i]`: occupied voxels among the first `i`.
    occupied_before: Vec<u32>,
}

impl Sorted {
    fn new(map: &OccupancyMap) -> Self {
        let mut entries: Vec<(u64, bool)> =
            map.known().map(|(k, s)| (morton(&k), s == Occupancy::Occupied)).collect();
        entries.sort_unstable_by_key(|e| e.0);
        let mut occupied_before = Vec::with_capacity(entries.len() + 1);
        let mut n = 0;
        occupied_before.push(0);
        for e in &entries {
            n += u32::from(e.1);
            occupied_before.push(n);
        }
        Self { codes: entries.into_iter().map(|e| e.0).collect(), occupied_before }
    }

    /// What a child covering `range` at `level` (0 = voxel) is in the file.
    fn kind(&self, range: std::ops::Range<usize>, level: u32) -> Child {
        if range.is_empty() {
            return Child::None;
        }
        let occupied = (self.occupied_before[range.end] - self.occupied_before[range.start]) as usize;
        let full = range.len() as u64 == 1u64 << (3 * level);
        if full && occupied == range.len() {
            Child::Occupied
        } else if full && occupied == 0 {
            Child::Free
        } else {
            Child::Inner
        }
    }

    /// The eight children's ranges of the node covering `range` at `level`.
    fn children(&self, range: std::ops::Range<usize>, level: u32) -> [std::ops::Range<usize>; 8] {
        let shift = 3 * (level - 1);
        let codes = &self.codes[range.clone()];
        let mut out: [std::ops::Range<usize>; 8] = Default::default();
        let mut start = 0;
        for (c, r) in out.iter_mut().enumerate() {
            let end = start + codes[start..].partition_point(|&m| ((m >> shift) & 7) as usize <= c);
            *r = range.start + start..range.start + end;
            start = end;
        }
        out
    }

    /// Nodes of the subtree at `range`, `level`, itself included.
    fn count(&self, range: std::ops::Range<usize>, level: u32) -> u64 {
        match self.kind(range.clone(), level) {
            Child::None => 0,
            Child::Occupied | Child::Free => 1,
            Child::Inner => {
                1 + self.children(range, level).into_iter().map(|r| self.count(r, level - 1)).sum::<u64>()
            }
        }
    }

    fn write_node(&self, out: &mut impl Write, range: std::ops::Range<usize>, level: u32) -> io::Result<()> {
        let children = self.children(range, level);
        let kinds = children.clone().map(|r| self.kind(r, level - 1));
        let mut bytes = [0u8; 2];
        for (i, kind) in kinds.iter().enumerate() {
            let bits = match kind {
                Child::None => 0b00,
                Child::Occupied => 0b10,
                Child::Free => 0b01,
                Child::Inner => 0b11,
            };
            bytes[i / 4] |= bits << (2 * (i % 4));
        }
        out.write_all(&bytes)?;
        for (r, kind) in children.into_iter().zip(kinds) {
            if kind == Child::Inner {
                self.write_node(out, r, level - 1)?;
            }
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Child {
    None,
    Occupied,
    Free,
    Inner,
}

/// Writes `map` as a `.bt` file.
pub fn write(map: &OccupancyMap, out: &mut impl Write) -> io::Result<()> {
    let sorted = Sorted::new(map);
    let all = 0..sorted.codes.len();
    // The root is an inner node whenever anything is known (a full uniform tree cannot happen).
    let size = if all.is_empty() {
        0
    } else {
        1 + sorted
            .children(all.clone(), TREE_DEPTH)
            .into_iter()
            .map(|r| sorted.count(r, TREE_DEPTH - 1))
            .sum::<u64>()
    };
    write!(
        out,
        "{HEADER}\n# (feel free to add / change comments, but leave the first line as it is!)\n#\nid OcTree\nsize {size}\nres {}\ndata\n",
        map.resolution_m()
    )?;
    if size > 0 {
        sorted.write_node(out, all, TREE_DEPTH)?;
    }
    Ok(())
}

/// Reads a `.bt` file into a map with `params` (its resolution replaced by the file's). Leaves get
/// the clamp of their side, as OctoMap reads them.
pub fn read(input: &mut impl BufRead, params: &MapParams) -> Result<OccupancyMap, BtError> {
    let mut line = String::new();
    input.read_line(&mut line)?;
    if !line.starts_with(HEADER) {
        return Err(BtError::Format(format!("first line is {:?}, not {HEADER:?}", line.trim_end())));
    }
    let (mut id, mut size, mut res) = (None, None, None);
    loop {
        line.clear();
        if input.read_line(&mut line)? == 0 {
            return Err(BtError::Format("the header ends without a `data` line".into()));
        }
        let l = line.trim();
        if l.starts_with('#') || l.is_empty() {
            continue;
        }
        let (word, value) = l.split_once(' ').unwrap_or((l, ""));
        match word {
            "id" => id = Some(value.trim().to_string()),
            "size" => size = Some(parse::<u64>("size", value)?),
            "res" => res = Some(parse::<f64>("res", value)?),
            "data" => break,
            other => return Err(BtError::Format(format!("unknown header line {other:?}"))),
        }
    }
    if id.as_deref() != Some("OcTree") {
        return Err(BtError::Format(format!("tree type {id:?}, expected OcTree")));
    }
    let size = size.ok_or_else(|| BtError::Format("no size line".into()))?;
    let res = res.ok_or_else(|| BtError::Format("no res line".into()))?;
    let mut map = OccupancyMap::new(MapParams { resolution_m: res, ..params.clone() })
        .map_err(|e| BtError::Format(format!("res {res}: {e}")))?;
    let mut reader = NodeReader { input, nodes: 0, voxels: 0, map: &mut map };
    if size > 0 {
        reader.nodes = 1;
        reader.node(0, TREE_DEPTH)?;
    }
    if reader.nodes != size {
        return Err(BtError::Format(format!(
            "the header says {size} nodes, the data holds {}",
            reader.nodes
        )));
    }
    map.version = u64::from(size > 0);
    Ok(map)
}

fn parse<T: std::str::FromStr>(name: &str, value: &str) -> Result<T, BtError>
where
    T::Err: std::fmt::Display,
{
    value.trim().parse::<T>().map_err(|e| BtError::Format(format!("{name} {value:?}: {e}")))
}

struct NodeReader<'a, R> {
    input: &'a mut R,
    nodes: u64,
    voxels: u64,
    map: &'a mut OccupancyMap,
}

impl<R: Read> NodeReader<'_, R> {
    fn node(&mut self, prefix: u64, level: u32) -> Result<(), BtError> {
        let mut bytes = [0u8; 2];
        self.input
            .read_exact(&mut bytes)
            .map_err(|e| BtError::Format(format!("tree data cut short: {e}")))?;
        let mut inner = Vec::new();
        for i in 0..8u64 {
            let bits = (bytes[(i / 4) as usize] >> (2 * (i % 4))) & 0b11;
            let child = (prefix << 3) | i;
            match bits {
                0b00 => continue,
                0b11 if level == 1 => {
                    return Err(BtError::Format("an inner node below the voxel level".into()));
                }
                0b11 => inner.push(child),
                leaf => self.leaf(
                    child,
                    level - 1,
                    if leaf == 0b10 { Occupancy::Occupied } else { Occupancy::Free },
                )?,
            }
            self.nodes += 1;
        }
        for child in inner {
            self.node(child, level - 1)?;
        }
        Ok(())
    }

    fn leaf(&mut self, code: u64, level: u32, state: Occupancy) -> Result<(), BtError> {
        let n = 1u64 << (3 * level);
        self.voxels += n;
        if self.voxels > MAX_VOXELS_READ {
            return Err(BtError::Format(format!("expands to more than {MAX_VOXELS_READ} voxels")));
        }
        let first = unmorton(code << (3 * level));
        self.map.fill_cube(&first, 1 << level, state);
        Ok(())
    }
}
