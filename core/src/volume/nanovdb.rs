//! NanoVDB files (ABI major version 32, what pbrt-v4 reads): the file's segments and
//! grid headers, its codecs (none, and ZIP through zlib; BLOSC is refused), and a float
//! grid's tree (root tiles → 32³ upper nodes → 16³ lower nodes → 8³ leaves) decoded into
//! [`FloatGrid`]: 8³ bricks over the grid's index box, each a leaf's 512 values or one
//! tile value, sampled trilinearly at integer index coordinates as NanoVDB's
//! `SampleFromVoxels<…, 1>` does (the sampler pbrt-v4's `nanovdb` medium uses).
//!
//! Owns the byte layout (little-endian, every offset checked against the buffer before it
//! is read: a bad file is an error naming what is wrong, never a panic) and the bounds
//! on what a file may make us allocate: a grid's claimed size is checked against
//! [`MAX_GRID_BYTES`] and, uncompressed, against the bytes present before anything is
//! allocated; a ZIP stream is inflated into a buffer that grows only with its output.
//! It must not know about media or rendering beyond the lookups.

use std::collections::{HashMap, HashSet};
use std::io::Read;

use glam::{Vec3, Vec3A};

/// "NanoVDB0", little-endian: the magic of a file's segments and of a grid's data.
const MAGIC: u64 = 0x3042_4456_6f6e_614e;
/// The ABI major version pbrt-v4's NanoVDB reads.
const MAJOR: u32 = 32;
const HEADER_BYTES: usize = 16;
const META_BYTES: usize = 176;
const GRID_DATA_BYTES: usize = 672;
const TREE_DATA_BYTES: usize = 64;
const ROOT_DATA_BYTES: usize = 64;
const ROOT_TILE_BYTES: usize = 32;
const UPPER_TABLE: usize = 8256;
const UPPER_BYTES: usize = UPPER_TABLE + 32768 * 8;
const LOWER_TABLE: usize = 1088;
const LOWER_BYTES: usize = LOWER_TABLE + 4096 * 8;
const LEAF_VALUES: usize = 96;
const LEAF_BYTES: usize = LEAF_VALUES + 512 * 4;
/// NanoVDB's `GridType::Float`.
const GRID_TYPE_FLOAT: u32 = 1;
/// NanoVDB's `GridClass` values pbrt-v4 accepts: unknown and fog volume.
const CLASS_UNKNOWN: u32 = 0;
const CLASS_FOG_VOLUME: u32 = 2;
/// The longest grid name read.
const MAX_NAME_BYTES: u32 = 4096;

/// The largest grid (its in-memory size, as the file claims it) a file may hold.
pub const MAX_GRID_BYTES: u64 = 1 << 32;
/// The most 8³ bricks a grid's index box may span (4 bytes each once built).
pub const MAX_BRICKS: u64 = 1 << 27;

/// What is wrong with a NanoVDB file.
#[derive(Debug, thiserror::Error)]
pub enum NanoVdbError {
    /// It ends before something it promises.
    #[error("truncated: {what} needs bytes {start}..{end}, the data has {len}")]
    Truncated {
        /// What was being read.
        what: &'static str,
        /// Where it starts.
        start: u64,
        /// Where it would end.
        end: u64,
        /// Bytes available.
        len: u64,
    },
    /// The first eight bytes of a segment are not NanoVDB's.
    #[error("not a NanoVDB file: magic {0:#018x} (\"NanoVDB0\" expected)")]
    Magic(u64),
    /// A NanoVDB file rayfarm (and pbrt-v4) does not read.
    #[error("{0}")]
    Unsupported(String),
    /// Its contents contradict themselves.
    #[error("{0}")]
    Corrupt(String),
}

type Result<T> = std::result::Result<T, NanoVdbError>;

/// Bounds-checked little-endian reads from a byte slice.
struct Bytes<'a>(&'a [u8]);

impl<'a> Bytes<'a> {
    fn slice(&self, at: usize, n: usize, what: &'static str) -> Result<&'a [u8]> {
        let end = at.checked_add(n).filter(|&e| e <= self.0.len());
        end.map(|e| &self.0[at..e]).ok_or(NanoVdbError::Truncated {
            what,
            start: at as u64,
            end: at as u64 + n as u64,
            len: self.0.len() as u64,
        })
    }
    fn u16(&self, at: usize, what: &'static str) -> Result<u16> {
        Ok(u16::from_le_bytes(
            self.slice(at, 2, what)?.try_into().unwrap(),
        ))
    }
    fn u32(&self, at: usize, what: &'static str) -> Result<u32> {
        Ok(u32::from_le_bytes(
            self.slice(at, 4, what)?.try_into().unwrap(),
        ))
    }
    fn i32(&self, at: usize, what: &'static str) -> Result<i32> {
        Ok(self.u32(at, what)? as i32)
    }
    fn u64(&self, at: usize, what: &'static str) -> Result<u64> {
        Ok(u64::from_le_bytes(
            self.slice(at, 8, what)?.try_into().unwrap(),
        ))
    }
    fn f32(&self, at: usize, what: &'static str) -> Result<f32> {
        Ok(f32::from_bits(self.u32(at, what)?))
    }
    fn f64(&self, at: usize, what: &'static str) -> Result<f64> {
        Ok(f64::from_bits(self.u64(at, what)?))
    }
}

/// How a segment's grids are stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Codec {
    None,
    Zip,
}

/// One grid of a file, as its segment's header describes it.
#[derive(Clone, Debug)]
pub struct GridEntry<'a> {
    /// Its name.
    pub name: String,
    /// Its size in memory.
    pub grid_bytes: u64,
    /// Leaf nodes it says it has.
    pub leaves: u64,
    /// Its index box (inclusive), as the header says.
    pub index_box: [[i32; 3]; 2],
    codec: Codec,
    payload: &'a [u8],
}

fn version_text(v: u32) -> String {
    format!("{}.{}.{}", v >> 21, (v >> 10) & 0x7ff, v & 0x3ff)
}

/// The grids of a NanoVDB file, segment by segment; refuses a file that is not one, of
/// another major version, compressed with BLOSC, or whose sizes run past its end.
pub fn entries(file: &[u8]) -> Result<Vec<GridEntry<'_>>> {
    let b = Bytes(file);
    let mut out = Vec::new();
    let mut at = 0usize;
    if file.is_empty() {
        return Err(NanoVdbError::Corrupt("the file is empty".into()));
    }
    while at < file.len() {
        let magic = b.u64(at, "segment header")?;
        b.slice(at, HEADER_BYTES, "segment header")?;
        if magic != MAGIC {
            if magic.swap_bytes() == MAGIC {
                return Err(NanoVdbError::Unsupported(
                    "big-endian NanoVDB file (byte order reversed)".into(),
                ));
            }
            return Err(NanoVdbError::Magic(magic));
        }
        let version = b.u32(at + 8, "segment header")?;
        if version >> 21 != MAJOR {
            return Err(NanoVdbError::Unsupported(format!(
                "NanoVDB version {} (pbrt-v4 and rayfarm read major version {MAJOR})",
                version_text(version)
            )));
        }
        let count = b.u16(at + 12, "segment header")?;
        let codec = match b.u16(at + 14, "segment header")? {
            0 => Codec::None,
            1 => Codec::Zip,
            2 => {
                return Err(NanoVdbError::Unsupported(
                    "BLOSC-compressed NanoVDB file: rayfarm reads uncompressed and ZIP files \
                     (re-save it with nanovdb_convert's ZIP or no codec)"
                        .into(),
                ));
            }
            c => return Err(NanoVdbError::Corrupt(format!("unknown codec {c}"))),
        };
        at += HEADER_BYTES;
        let mut metas = Vec::with_capacity(usize::from(count).min(64));
        for _ in 0..count {
            let m = b.slice(at, META_BYTES, "grid header")?;
            let m = Bytes(m);
            let grid_bytes = m.u64(0, "grid header")?;
            let file_bytes = m.u64(8, "grid header")?;
            let name_bytes = m.u32(136, "grid header")?;
            if name_bytes > MAX_NAME_BYTES {
                return Err(NanoVdbError::Corrupt(format!(
                    "a grid name of {name_bytes} bytes (at most {MAX_NAME_BYTES})"
                )));
            }
            let name = b.slice(at + META_BYTES, name_bytes as usize, "grid name")?;
            let name = name.split(|&c| c == 0).next().unwrap_or_default();
            let mut index_box = [[0i32; 3]; 2];
            for (k, v) in index_box.iter_mut().flatten().enumerate() {
                *v = m.i32(88 + 4 * k, "grid header")?;
            }
            metas.push((
                String::from_utf8_lossy(name).into_owned(),
                grid_bytes,
                file_bytes,
                u64::from(m.u32(140, "grid header")?),
                index_box,
            ));
            at += META_BYTES + name_bytes as usize;
        }
        for (name, grid_bytes, file_bytes, leaves, index_box) in metas {
            let n = usize::try_from(file_bytes).unwrap_or(usize::MAX);
            let payload = b.slice(at, n, "grid data")?;
            if grid_bytes > MAX_GRID_BYTES {
                return Err(NanoVdbError::Unsupported(format!(
                    "grid \"{name}\" claims {grid_bytes} bytes (at most {MAX_GRID_BYTES})"
                )));
            }
            if codec == Codec::None && grid_bytes != file_bytes {
                return Err(NanoVdbError::Corrupt(format!(
                    "grid \"{name}\": {grid_bytes} bytes in memory but {file_bytes} stored \
                     uncompressed"
                )));
            }
            out.push(GridEntry {
                name,
                grid_bytes,
                leaves,
                index_box,
                codec,
                payload,
            });
            at += n;
        }
    }
    Ok(out)
}

impl GridEntry<'_> {
    /// Its grid's bytes, inflated where the file compressed them.
    pub fn data(&self) -> Result<std::borrow::Cow<'_, [u8]>> {
        match self.codec {
            Codec::None => Ok(self.payload.into()),
            Codec::Zip => {
                let b = Bytes(self.payload);
                let n = b.u64(0, "compressed grid size")?;
                let z = b.slice(
                    8,
                    usize::try_from(n).unwrap_or(usize::MAX),
                    "compressed grid",
                )?;
                let mut out = Vec::with_capacity(self.grid_bytes.min(64 << 20) as usize);
                flate2::read::ZlibDecoder::new(z)
                    .take(self.grid_bytes + 1)
                    .read_to_end(&mut out)
                    .map_err(|e| {
                        NanoVdbError::Corrupt(format!("grid \"{}\": ZIP data: {e}", self.name))
                    })?;
                if out.len() as u64 != self.grid_bytes {
                    return Err(NanoVdbError::Corrupt(format!(
                        "grid \"{}\" inflates to {}{} bytes, its header says {}",
                        self.name,
                        if out.len() as u64 > self.grid_bytes {
                            "more than "
                        } else {
                            ""
                        },
                        out.len().min(self.grid_bytes as usize),
                        self.grid_bytes
                    )));
                }
                Ok(out.into())
            }
        }
    }

    /// Bytes its [`FloatGrid`] takes once built, from the header alone (for a worker's
    /// memory estimate): its bricks and its leaves' values.
    pub fn built_bytes(&self) -> u64 {
        let [lo, hi] = self.index_box;
        let bricks: u64 = (0..3)
            .map(|a| ((i64::from(hi[a]) >> 3) - (i64::from(lo[a]) >> 3) + 1).max(0) as u64)
            .product();
        bricks.saturating_mul(4) + self.leaves.saturating_mul(2048 + 4)
    }
}

/// The entry named `name`, if the file has one.
pub fn find<'a, 'b>(entries: &'a [GridEntry<'b>], name: &str) -> Option<&'a GridEntry<'b>> {
    entries.iter().find(|e| e.name == name)
}

/// Checks a NanoVDB file as a medium will read it: its density grid present, and that and
/// its temperature grid (when there is one) decoding as float fog volumes.
pub fn check_file(
    bytes: &[u8],
    density: &str,
    temperature: &str,
) -> std::result::Result<(), String> {
    let entries = entries(bytes).map_err(|e| e.to_string())?;
    let decode = |grid: &str| -> std::result::Result<bool, String> {
        let Some(e) = find(&entries, grid) else {
            return Ok(false);
        };
        let data = e.data().map_err(|e| e.to_string())?;
        FloatGrid::decode(&data, grid).map_err(|e| e.to_string())?;
        Ok(true)
    };
    if !decode(density)? {
        let names: Vec<_> = entries.iter().map(|e| format!("\"{}\"", e.name)).collect();
        return Err(format!(
            "no grid named \"{density}\" (it has {})",
            if names.is_empty() {
                "none".to_owned()
            } else {
                names.join(", ")
            }
        ));
    }
    decode(temperature)?;
    Ok(())
}

/// A brick's entry: a leaf index, or with this bit a constant's.
const CONST_BIT: u32 = 1 << 31;

/// A float grid of a NanoVDB file, decoded: values at integer index coordinates.
#[derive(Clone, Debug)]
pub struct FloatGrid {
    /// World (medium space) → index: `inv · (p − vec)` (NanoVDB's `worldToIndexF`).
    inv: [f32; 9],
    vec: Vec3A,
    /// The grid's world box as the file gives it.
    pub world_box: [Vec3; 2],
    /// Index of the first brick on each axis (index coordinate ÷ 8).
    brick0: [i32; 3],
    nb: [u32; 3],
    bricks: Vec<u32>,
    values: Vec<f32>,
    /// Each leaf's largest value.
    leaf_max: Vec<f32>,
    consts: Vec<f32>,
    background: f32,
}

impl FloatGrid {
    /// Decodes grid `name` of `file`: `Ok(None)` when the file has no such grid.
    pub fn read(file: &[u8], name: &str) -> Result<Option<FloatGrid>> {
        let entries = entries(file)?;
        let Some(e) = find(&entries, name) else {
            return Ok(None);
        };
        let data = e.data()?;
        FloatGrid::decode(&data, name).map(Some)
    }

    /// Decodes a grid's in-memory bytes.
    pub fn decode(data: &[u8], name: &str) -> Result<FloatGrid> {
        let b = Bytes(data);
        b.slice(0, GRID_DATA_BYTES + TREE_DATA_BYTES, "grid and tree data")?;
        let magic = b.u64(0, "grid data")?;
        if magic != MAGIC {
            return Err(NanoVdbError::Corrupt(format!(
                "grid \"{name}\": data magic {magic:#018x}, not \"NanoVDB0\""
            )));
        }
        let ty = b.u32(636, "grid data")?;
        if ty != GRID_TYPE_FLOAT {
            return Err(NanoVdbError::Unsupported(format!(
                "grid \"{name}\" holds values of NanoVDB type {ty}, not float (type 1)"
            )));
        }
        let class = b.u32(632, "grid data")?;
        if class != CLASS_FOG_VOLUME && class != CLASS_UNKNOWN {
            return Err(NanoVdbError::Unsupported(format!(
                "grid \"{name}\" is of NanoVDB class {class}, not a fog volume (class 2)"
            )));
        }
        let mut inv = [0f32; 9];
        for (k, v) in inv.iter_mut().enumerate() {
            *v = b.f32(332 + 4 * k, "grid map")?;
        }
        let vec = Vec3A::new(
            b.f32(368, "grid map")?,
            b.f32(372, "grid map")?,
            b.f32(376, "grid map")?,
        );
        let mut wb = [0f64; 6];
        for (k, v) in wb.iter_mut().enumerate() {
            *v = b.f64(560 + 8 * k, "grid world box")?;
        }
        let world_box = [
            Vec3::new(wb[0] as f32, wb[1] as f32, wb[2] as f32),
            Vec3::new(wb[3] as f32, wb[4] as f32, wb[5] as f32),
        ];
        if !(inv.iter().all(|v| v.is_finite())
            && vec.is_finite()
            && world_box[0].is_finite()
            && world_box[1].is_finite()
            && world_box[0].cmple(world_box[1]).all())
        {
            return Err(NanoVdbError::Corrupt(format!(
                "grid \"{name}\": its map or world box is not finite or empty"
            )));
        }
        let tree = GRID_DATA_BYTES;
        let offset = |k: usize| -> Result<usize> {
            let o = b.u64(tree + 8 * k, "tree data")?;
            usize::try_from(o)
                .ok()
                .and_then(|o| o.checked_add(tree))
                .filter(|&o| o < data.len())
                .ok_or_else(|| {
                    NanoVdbError::Corrupt(format!("grid \"{name}\": node offset {o} out of range"))
                })
        };
        let root = offset(3)?;
        let rb = Bytes(b.slice(root, ROOT_DATA_BYTES, "root data")?);
        let mut lo = [0i32; 3];
        let mut hi = [0i32; 3];
        for a in 0..3 {
            lo[a] = rb.i32(4 * a, "root data")?;
            hi[a] = rb.i32(12 + 4 * a, "root data")?;
        }
        let tiles = rb.u32(24, "root data")? as usize;
        let background = rb.f32(28, "root data")?;
        b.slice(
            root + ROOT_DATA_BYTES,
            tiles.saturating_mul(ROOT_TILE_BYTES),
            "root tiles",
        )?;
        let mut walk = Walk {
            b: &b,
            name,
            leaves: Vec::new(),
            tiles: Vec::new(),
            seen: HashSet::new(),
        };
        for t in 0..tiles {
            let at = root + ROOT_DATA_BYTES + t * ROOT_TILE_BYTES;
            let key = b.u64(at, "root tile")?;
            let child = b.u64(at + 8, "root tile")? as i64;
            let coord = |shift: u32| (((key >> shift) & 0x1f_ffff) as u32).wrapping_shl(12) as i32;
            let origin = [coord(42), coord(21), coord(0)];
            if child == 0 {
                walk.tile(origin, 12, b.f32(at + 20, "root tile")?, background);
            } else {
                let node = walk.child(root, child, UPPER_BYTES, "upper node")?;
                walk.upper(node, origin, background)?;
            }
        }
        let Walk { leaves, tiles, .. } = walk;
        // The bricks span the index box and every leaf (a leaf may hold only inactive
        // values outside the active box).
        let (mut blo, mut bhi) = if lo.iter().zip(&hi).all(|(l, h)| l <= h) {
            (lo.map(|v| v >> 3), hi.map(|v| v >> 3))
        } else {
            ([i32::MAX; 3], [i32::MIN; 3])
        };
        for (origin, _) in &leaves {
            for a in 0..3 {
                blo[a] = blo[a].min(origin[a] >> 3);
                bhi[a] = bhi[a].max(origin[a] >> 3);
            }
        }
        if blo[0] > bhi[0] {
            // No leaf and no box: an empty grid, background everywhere.
            blo = [0; 3];
            bhi = [-1; 3];
        }
        let nb = [0, 1, 2].map(|a| (i64::from(bhi[a]) - i64::from(blo[a]) + 1).max(0) as u64);
        let count = nb.iter().product::<u64>();
        if count > MAX_BRICKS {
            return Err(NanoVdbError::Unsupported(format!(
                "grid \"{name}\" spans {count} bricks of 8³ voxels (at most {MAX_BRICKS})"
            )));
        }
        let mut g = FloatGrid {
            inv,
            vec,
            world_box,
            brick0: blo,
            nb: nb.map(|v| v as u32),
            bricks: vec![CONST_BIT; count as usize],
            values: Vec::with_capacity(leaves.len() * 512),
            leaf_max: Vec::with_capacity(leaves.len()),
            consts: vec![background],
            background,
        };
        let mut consts: HashMap<u32, u32> = HashMap::from([(background.to_bits(), 0)]);
        for (origin, log2, value) in tiles {
            let k = *consts.entry(value.to_bits()).or_insert_with(|| {
                g.consts.push(value);
                (g.consts.len() - 1) as u32
            });
            g.fill(origin, log2, CONST_BIT | k);
        }
        for (origin, at) in leaves {
            let vals = b.slice(at + LEAF_VALUES, 512 * 4, "leaf values")?;
            let start = g.values.len();
            g.values.extend(
                vals.chunks_exact(4)
                    .map(|c| f32::from_le_bytes(c.try_into().unwrap())),
            );
            let leaf = &g.values[start..];
            if leaf.iter().any(|v| !v.is_finite()) {
                return Err(NanoVdbError::Corrupt(format!(
                    "grid \"{name}\": a value at {origin:?} is not finite"
                )));
            }
            g.leaf_max
                .push(leaf.iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v)));
            let index = (g.leaf_max.len() - 1) as u32;
            g.fill(origin, 3, index);
        }
        if g.consts.iter().any(|v| !v.is_finite()) {
            return Err(NanoVdbError::Corrupt(format!(
                "grid \"{name}\": a tile value is not finite"
            )));
        }
        Ok(g)
    }

    /// Sets the bricks of the `2^log2`-voxel cube at `origin` (clipped to the bricks).
    fn fill(&mut self, origin: [i32; 3], log2: u32, entry: u32) {
        let side = 1i64 << (log2 - 3);
        let mut r = [(0i64, 0i64); 3];
        for a in 0..3 {
            let b0 = (i64::from(origin[a]) >> 3) - i64::from(self.brick0[a]);
            r[a] = (b0.max(0), (b0 + side).min(i64::from(self.nb[a])));
            if r[a].0 >= r[a].1 {
                return;
            }
        }
        let [nx, ny, _] = self.nb.map(i64::from);
        for z in r[2].0..r[2].1 {
            for y in r[1].0..r[1].1 {
                let row = ((z * ny + y) * nx) as usize;
                self.bricks[row + r[0].0 as usize..row + r[0].1 as usize].fill(entry);
            }
        }
    }

    /// The value at index coordinate `ijk` (the background outside the bricks).
    #[inline]
    pub fn value(&self, ijk: [i32; 3]) -> f32 {
        let mut at = 0usize;
        let mut stride = 1usize;
        for ((&c, &b0), &nb) in ijk.iter().zip(&self.brick0).zip(&self.nb) {
            let b = (c >> 3).wrapping_sub(b0);
            if b < 0 || b as u32 >= nb {
                return self.background;
            }
            at += b as usize * stride;
            stride *= nb as usize;
        }
        let e = self.bricks[at];
        if e & CONST_BIT != 0 {
            self.consts[(e & !CONST_BIT) as usize]
        } else {
            let n = (((ijk[0] & 7) << 6) | ((ijk[1] & 7) << 3) | (ijk[2] & 7)) as usize;
            self.values[e as usize * 512 + n]
        }
    }

    /// Index coordinates of world (medium space) point `p`.
    #[inline]
    pub fn index_of(&self, p: Vec3A) -> Vec3A {
        let q = p - self.vec;
        let m = &self.inv;
        Vec3A::new(
            m[0] * q.x + m[1] * q.y + m[2] * q.z,
            m[3] * q.x + m[4] * q.y + m[5] * q.z,
            m[6] * q.x + m[7] * q.y + m[8] * q.z,
        )
    }

    /// The trilinear interpolation of the eight values around world point `p`.
    #[inline]
    pub fn sample_world(&self, p: Vec3A) -> f32 {
        let x = self.index_of(p);
        let f = x.floor();
        let (w, i) = (x - f, [f.x as i32, f.y as i32, f.z as i32]);
        let v = |dx: i32, dy: i32, dz: i32| self.value([i[0] + dx, i[1] + dy, i[2] + dz]);
        let lerp = |t: f32, a: f32, b: f32| a + t * (b - a);
        let x0 = lerp(
            w.y,
            lerp(w.z, v(0, 0, 0), v(0, 0, 1)),
            lerp(w.z, v(0, 1, 0), v(0, 1, 1)),
        );
        let x1 = lerp(
            w.y,
            lerp(w.z, v(1, 0, 0), v(1, 0, 1)),
            lerp(w.z, v(1, 1, 0), v(1, 1, 1)),
        );
        lerp(w.x, x0, x1)
    }

    /// An upper bound of the values trilinear interpolation can give in the world box
    /// `lo`–`hi`: the largest value of the bricks that the box's index box (widened by a
    /// voxel for the interpolation) touches.
    pub fn max_in_world(&self, lo: Vec3A, hi: Vec3A) -> f32 {
        let mut a = [i64::MAX; 3];
        let mut b = [i64::MIN; 3];
        for c in 0..8 {
            let p = Vec3A::new(
                if c & 1 == 0 { lo.x } else { hi.x },
                if c & 2 == 0 { lo.y } else { hi.y },
                if c & 4 == 0 { lo.z } else { hi.z },
            );
            let x = self.index_of(p);
            for k in 0..3 {
                a[k] = a[k].min(x[k].floor() as i64 - 1);
                b[k] = b[k].max(x[k].floor() as i64 + 1);
            }
        }
        let mut m = f32::NEG_INFINITY;
        let mut r = [(0i64, 0i64); 3];
        for k in 0..3 {
            let (b0, nb) = (i64::from(self.brick0[k]), i64::from(self.nb[k]));
            let (s, e) = ((a[k] >> 3) - b0, (b[k] >> 3) - b0);
            if s < 0 || e >= nb {
                m = m.max(self.background);
            }
            r[k] = (s.max(0), e.min(nb - 1));
            if r[k].0 > r[k].1 {
                return m.max(self.background).max(0.0);
            }
        }
        let [nx, ny, _] = self.nb.map(|v| v as usize);
        for z in r[2].0..=r[2].1 {
            for y in r[1].0..=r[1].1 {
                for x in r[0].0..=r[0].1 {
                    let e = self.bricks[(z as usize * ny + y as usize) * nx + x as usize];
                    m = m.max(if e & CONST_BIT != 0 {
                        self.consts[(e & !CONST_BIT) as usize]
                    } else {
                        self.leaf_max[e as usize]
                    });
                }
            }
        }
        m.max(0.0)
    }

    /// Bytes it holds.
    pub fn bytes(&self) -> usize {
        4 * (self.bricks.len() + self.values.len() + self.leaf_max.len() + self.consts.len())
    }
}

/// The walk down a grid's tree: leaves found (origin, byte offset) and constant tiles
/// (origin, log2 of their side, value); each node may be reached once.
struct Walk<'a, 'b> {
    b: &'a Bytes<'b>,
    name: &'a str,
    leaves: Vec<([i32; 3], usize)>,
    tiles: Vec<([i32; 3], u32, f32)>,
    seen: HashSet<usize>,
}

impl Walk<'_, '_> {
    /// The child at `parent + offset`, `bytes` long; refused when out of range or
    /// reached before (a tree has no shared nodes, and a file that shares them could
    /// make the walk exponential).
    fn child(
        &mut self,
        parent: usize,
        offset: i64,
        bytes: usize,
        what: &'static str,
    ) -> Result<usize> {
        let at = (parent as i64)
            .checked_add(offset)
            .and_then(|a| usize::try_from(a).ok())
            .ok_or_else(|| {
                NanoVdbError::Corrupt(format!(
                    "grid \"{}\": {what} offset out of range",
                    self.name
                ))
            })?;
        self.b.slice(at, bytes, what)?;
        if !self.seen.insert(at) {
            return Err(NanoVdbError::Corrupt(format!(
                "grid \"{}\": {what} at byte {at} is reached twice (not a tree)",
                self.name
            )));
        }
        Ok(at)
    }

    fn tile(&mut self, origin: [i32; 3], log2: u32, value: f32, background: f32) {
        if value.to_bits() != background.to_bits() {
            self.tiles.push((origin, log2, value));
        }
    }

    fn mask_bit(&self, at: usize, n: usize) -> Result<bool> {
        Ok(self.b.u64(at + 8 * (n >> 6), "node mask")? >> (n & 63) & 1 != 0)
    }

    fn upper(&mut self, node: usize, origin: [i32; 3], background: f32) -> Result<()> {
        let child_mask = node + 32 + 4096;
        for n in 0..32768usize {
            let o = [
                origin[0] + (((n >> 10) & 31) << 7) as i32,
                origin[1] + (((n >> 5) & 31) << 7) as i32,
                origin[2] + ((n & 31) << 7) as i32,
            ];
            let slot = node + UPPER_TABLE + 8 * n;
            if self.mask_bit(child_mask, n)? {
                let off = self.b.u64(slot, "upper node")? as i64;
                let lower = self.child(node, off, LOWER_BYTES, "lower node")?;
                self.lower(lower, o, background)?;
            } else {
                let v = self.b.f32(slot, "upper node")?;
                self.tile(o, 7, v, background);
            }
        }
        Ok(())
    }

    fn lower(&mut self, node: usize, origin: [i32; 3], background: f32) -> Result<()> {
        let child_mask = node + 32 + 512;
        for n in 0..4096usize {
            let o = [
                origin[0] + (((n >> 8) & 15) << 3) as i32,
                origin[1] + (((n >> 4) & 15) << 3) as i32,
                origin[2] + ((n & 15) << 3) as i32,
            ];
            let slot = node + LOWER_TABLE + 8 * n;
            if self.mask_bit(child_mask, n)? {
                let off = self.b.u64(slot, "lower node")? as i64;
                let leaf = self.child(node, off, LEAF_BYTES, "leaf")?;
                self.leaves.push((o, leaf));
            } else {
                let v = self.b.f32(slot, "lower node")?;
                self.tile(o, 3, v, background);
            }
        }
        Ok(())
    }
}
