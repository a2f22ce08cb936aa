//! A job's film tiles on disk: `DATA_DIR/jobs/ID/tiles`, where the master keeps the
//! tiles it let go of (final ones, and copies for checkpoints) so that a film need not
//! fit in memory and a restart finds it again.
//!
//! Layout: a header (magic, the [`TileGrid`], the slot size, CRC-32), then two fixed
//! slots per tile at `base + (2·tile + k)·slot_bytes`. A tile is written whole into the
//! slot that does not hold its newest copy, with its journal position (`seq`: the copy
//! holds every committed block up to that record) and a CRC-32 of its sums, so a crash
//! mid-write leaves the older copy readable. Reading takes the newest slot whose CRC
//! holds. Sums are [`PixelSums::write_le`]'s fixed layout. The file is sparse: a tile
//! never written takes no disk.
//!
//! This module owns the format only; when tiles are written is `crate::durable`'s call
//! and which are kept in memory `crate::state`'s.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use rayfarm_core::{PixelSums, TileGrid};

/// First bytes of a tile file; the digit is its format.
const MAGIC: &[u8; 8] = b"RFTILE1\n";

/// First bytes of a written slot.
const SLOT_MAGIC: u32 = u32::from_le_bytes(*b"TILE");

/// Bytes of a slot's header: magic, tile index, seq, pixel count, CRC-32.
const SLOT_HEADER: u64 = 4 + 4 + 8 + 4 + 4;

/// Where the first slot starts: a page past the header, at least.
const ALIGN: u64 = 4096;

/// What went wrong with a tile file: as with the other per-job files.
pub use crate::checkpoint::FileError as TileError;

/// A tile as read back: its sums and the journal position they cover.
#[derive(Clone, Debug, PartialEq)]
pub struct StoredTile {
    /// Every committed block up to this journal record is in `sums`.
    pub seq: u64,
    /// Row-major over the tile's rectangle.
    pub sums: Vec<PixelSums>,
}

/// An open tile file.
#[derive(Debug)]
pub struct TileFile {
    path: PathBuf,
    file: File,
    grid: TileGrid,
    base: u64,
    slot_bytes: u64,
    /// Per tile, the slot of its newest copy as this handle knows it (`None`: unknown
    /// or unwritten); a write goes to the other one.
    newest: Vec<Option<(u64, u8)>>,
}

/// Where a job's tiles live.
pub fn tiles_path(data_dir: &Path, job: rayfarm_protocol::JobId) -> PathBuf {
    crate::checkpoint::job_dir(data_dir, job).join("tiles")
}

fn header_bytes(grid: &TileGrid, slot_bytes: u64) -> Vec<u8> {
    let mut h = Vec::with_capacity(32 + 4 * (grid.xs().len() + grid.ys().len()));
    h.extend_from_slice(&(grid.xs().len() as u32).to_le_bytes());
    h.extend_from_slice(&(grid.ys().len() as u32).to_le_bytes());
    for e in grid.xs().iter().chain(grid.ys()) {
        h.extend_from_slice(&e.to_le_bytes());
    }
    h.extend_from_slice(&slot_bytes.to_le_bytes());
    h
}

impl TileFile {
    /// Creates (or truncates) the file for `grid`.
    pub fn create(path: &Path, grid: &TileGrid) -> Result<Self, TileError> {
        let io = |source| TileError::Io {
            path: path.to_owned(),
            source,
        };
        if let Some(dir) = path.parent() {
            rayfarm_protocol::private::create_dir_all(dir).map_err(io)?;
        }
        let slot_bytes = SLOT_HEADER + grid.max_tile_area() * PixelSums::ENCODED_BYTES as u64;
        let body = header_bytes(grid, slot_bytes);
        let mut file = rayfarm_protocol::private::options()
            .read(true)
            .write(true)
            .create(true)
            .truncate(true)
            .open(path)
            .map_err(io)?;
        file.write_all(MAGIC).map_err(io)?;
        file.write_all(&(body.len() as u32).to_le_bytes())
            .map_err(io)?;
        file.write_all(&crc32fast::hash(&body).to_le_bytes())
            .map_err(io)?;
        file.write_all(&body).map_err(io)?;
        // Whole before any tile is written into it: a file cut short in its header is
        // not a tile file.
        file.sync_all().map_err(io)?;
        if let Some(dir) = path.parent() {
            crate::journal::sync_dir(dir).map_err(io)?;
        }
        let base = (16 + body.len() as u64).div_ceil(ALIGN) * ALIGN;
        Ok(Self {
            path: path.to_owned(),
            file,
            newest: vec![None; grid.len()],
            grid: grid.clone(),
            base,
            slot_bytes,
        })
    }

    /// Opens an existing file; `Ok(None)` when there is none.
    pub fn open(path: &Path) -> Result<Option<Self>, TileError> {
        let io = |source| TileError::Io {
            path: path.to_owned(),
            source,
        };
        let corrupt = |why: &str| TileError::Corrupt {
            path: path.to_owned(),
            why: why.to_owned(),
        };
        let mut file = match OpenOptions::new().read(true).write(true).open(path) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(io(e)),
        };
        let mut head = [0u8; 16];
        file.read_exact(&mut head)
            .map_err(|_| corrupt("shorter than its header"))?;
        if &head[..8] != MAGIC {
            return Err(corrupt("not a rayfarm tile file"));
        }
        let len = u32::from_le_bytes(head[8..12].try_into().expect("4 bytes")) as usize;
        let crc = u32::from_le_bytes(head[12..16].try_into().expect("4 bytes"));
        // Edges of at most 16385 columns and rows: 128 KiB.
        if len > 1 << 18 {
            return Err(corrupt("header longer than any grid's"));
        }
        let mut body = vec![0u8; len];
        file.read_exact(&mut body)
            .map_err(|_| corrupt("header cut short"))?;
        if crc32fast::hash(&body) != crc {
            return Err(corrupt("header CRC mismatch"));
        }
        let word = |i: usize| {
            body.get(4 * i..4 * i + 4)
                .map(|b| u32::from_le_bytes(b.try_into().unwrap()))
        };
        let (nx, ny) = (word(0).unwrap_or(0) as usize, word(1).unwrap_or(0) as usize);
        if len != 8 + 4 * (nx + ny) + 8 {
            return Err(corrupt("header length does not match its grid"));
        }
        let xs: Vec<u32> = (0..nx).filter_map(|i| word(2 + i)).collect();
        let ys: Vec<u32> = (0..ny).filter_map(|i| word(2 + nx + i)).collect();
        let slot_bytes = u64::from_le_bytes(body[len - 8..].try_into().expect("8 bytes"));
        let (w, h) = (
            xs.last().copied().unwrap_or(0),
            ys.last().copied().unwrap_or(0),
        );
        let grid = TileGrid::from_edges(w, h, xs, ys)
            .ok_or_else(|| corrupt("its grid's edges do not cut an image"))?;
        if slot_bytes != SLOT_HEADER + grid.max_tile_area() * PixelSums::ENCODED_BYTES as u64 {
            return Err(corrupt("slot size does not match its grid"));
        }
        Ok(Some(Self {
            path: path.to_owned(),
            file,
            newest: vec![None; grid.len()],
            grid,
            base: (16 + len as u64).div_ceil(ALIGN) * ALIGN,
            slot_bytes,
        }))
    }

    /// The grid the file was made for.
    pub fn grid(&self) -> &TileGrid {
        &self.grid
    }

    /// Where the file is.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn offset(&self, tile: usize, slot: u8) -> u64 {
        self.base + (2 * tile as u64 + slot as u64) * self.slot_bytes
    }

    /// Writes tile `tile`'s sums as of journal record `seq` into the slot that does not
    /// hold its newest copy. Not synced: [`TileFile::sync`] is.
    pub fn write(&mut self, tile: usize, seq: u64, sums: &[PixelSums]) -> Result<(), TileError> {
        let rect = self.grid.rect(tile);
        if sums.len() as u64 != rect.area() {
            return Err(TileError::Corrupt {
                path: self.path.clone(),
                why: format!(
                    "tile {tile} given {} pixels, it has {}",
                    sums.len(),
                    rect.area()
                ),
            });
        }
        // Never over the newest copy that reads whole (a torn newer one may go).
        if self.newest[tile].is_none() {
            self.read(tile)?;
        }
        let slot = match self.newest[tile] {
            Some((_, s)) => 1 - s,
            None => 0,
        };
        let mut payload = Vec::with_capacity(sums.len() * PixelSums::ENCODED_BYTES);
        for p in sums {
            p.write_le(&mut payload);
        }
        let mut buf = Vec::with_capacity(SLOT_HEADER as usize + payload.len());
        buf.extend_from_slice(&SLOT_MAGIC.to_le_bytes());
        buf.extend_from_slice(&(tile as u32).to_le_bytes());
        buf.extend_from_slice(&seq.to_le_bytes());
        buf.extend_from_slice(&(sums.len() as u32).to_le_bytes());
        buf.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
        buf.extend_from_slice(&payload);
        let at = self.offset(tile, slot);
        self.io(|f| {
            f.seek(SeekFrom::Start(at))?;
            f.write_all(&buf)
        })?;
        self.newest[tile] = Some((seq, slot));
        Ok(())
    }

    /// Makes what was written durable.
    pub fn sync(&mut self) -> Result<(), TileError> {
        self.io(|f| f.sync_data())
    }

    fn io<T>(&mut self, op: impl FnOnce(&mut File) -> std::io::Result<T>) -> Result<T, TileError> {
        op(&mut self.file).map_err(|source| TileError::Io {
            path: self.path.clone(),
            source,
        })
    }

    /// The seq of each slot's copy of `tile` whose header is whole (`None`: unwritten),
    /// with the payload's CRC.
    fn read_headers(&mut self, tile: usize) -> Result<[Option<(u64, u32)>; 2], TileError> {
        let mut out = [None, None];
        let area = self.grid.rect(tile).area();
        for (slot, o) in out.iter_mut().enumerate() {
            let at = self.offset(tile, slot as u8);
            let mut h = [0u8; SLOT_HEADER as usize];
            let read = self.io(|f| {
                f.seek(SeekFrom::Start(at))?;
                read_full(f, &mut h)
            })?;
            let word = |i: usize| u32::from_le_bytes(h[i..i + 4].try_into().expect("4 bytes"));
            if read == h.len()
                && word(0) == SLOT_MAGIC
                && word(4) as usize == tile
                && word(16) as u64 == area
            {
                let seq = u64::from_le_bytes(h[8..16].try_into().expect("8 bytes"));
                *o = Some((seq, word(20)));
            }
        }
        Ok(out)
    }

    /// The newest copy of `tile` whose CRC holds; `None` when it has none.
    pub fn read(&mut self, tile: usize) -> Result<Option<StoredTile>, TileError> {
        let mut slots: Vec<(u64, u32, u8)> = self
            .read_headers(tile)?
            .iter()
            .enumerate()
            .filter_map(|(s, h)| h.map(|(seq, crc)| (seq, crc, s as u8)))
            .collect();
        slots.sort_by_key(|s| std::cmp::Reverse(s.0));
        let n = self.grid.rect(tile).area() as usize;
        for (seq, crc, slot) in slots {
            let at = self.offset(tile, slot) + SLOT_HEADER;
            let mut payload = vec![0u8; n * PixelSums::ENCODED_BYTES];
            let read = self.io(|f| {
                f.seek(SeekFrom::Start(at))?;
                read_full(f, &mut payload)
            })?;
            if read != payload.len() || crc32fast::hash(&payload) != crc {
                tracing::warn!(path = %self.path.display(), tile, seq, "a torn tile copy; reading the older one");
                continue;
            }
            let sums = payload
                .chunks_exact(PixelSums::ENCODED_BYTES)
                .map(|b| PixelSums::read_le(b).expect("exact chunks"))
                .collect();
            self.newest[tile] = Some((seq, slot));
            return Ok(Some(StoredTile { seq, sums }));
        }
        Ok(None)
    }
}

/// Reads until `buf` is full or the file ends; how many bytes were read.
fn read_full(f: &mut File, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match f.read(&mut buf[n..])? {
            0 => break,
            k => n += k,
        }
    }
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sums(n: usize, seed: u32) -> Vec<PixelSums> {
        (0..n)
            .map(|i| {
                let mut p = PixelSums::default();
                p.add_sample([i as f32 * 0.5, seed as f32, 1.0], 1.0);
                p.time_ns = i as u64 + seed as u64;
                p
            })
            .collect()
    }

    #[test]
    fn tiles_round_trip_and_the_newest_copy_wins() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("jobs/1/tiles");
        let grid = TileGrid::regular(300, 130);
        let mut f = TileFile::create(&path, &grid).unwrap();
        let n = |i: usize| grid.rect(i).area() as usize;
        f.write(0, 7, &sums(n(0), 1)).unwrap();
        f.write(5, 9, &sums(n(5), 2)).unwrap();
        f.write(0, 12, &sums(n(0), 3)).unwrap();
        f.sync().unwrap();
        drop(f);
        let mut f = TileFile::open(&path).unwrap().unwrap();
        assert_eq!(f.grid(), &grid);
        assert_eq!(
            f.read(0).unwrap(),
            Some(StoredTile {
                seq: 12,
                sums: sums(n(0), 3)
            })
        );
        assert_eq!(f.read(5).unwrap().unwrap().seq, 9);
        assert_eq!(f.read(1).unwrap(), None);
        // A third write goes over the oldest copy, found from the file.
        f.write(0, 20, &sums(n(0), 4)).unwrap();
        assert_eq!(f.read(0).unwrap().unwrap().seq, 20);
        assert_eq!(
            TileFile::open(&dir.path().join("none"))
                .unwrap()
                .map(|_| ()),
            None
        );
    }

    #[test]
    fn a_torn_copy_falls_back_to_the_older_one_and_a_bad_header_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tiles");
        let grid = TileGrid::regular(40, 40);
        let mut f = TileFile::create(&path, &grid).unwrap();
        f.write(0, 3, &sums(1600, 1)).unwrap();
        f.write(0, 4, &sums(1600, 2)).unwrap();
        let torn = f.offset(0, 1) + SLOT_HEADER + 100;
        drop(f);
        let mut bytes = std::fs::read(&path).unwrap();
        bytes[torn as usize] ^= 0xff;
        std::fs::write(&path, &bytes).unwrap();
        let mut f = TileFile::open(&path).unwrap().unwrap();
        assert_eq!(f.read(0).unwrap().unwrap().seq, 3);
        bytes[20] ^= 1;
        std::fs::write(&path, &bytes).unwrap();
        let e = TileFile::open(&path).unwrap_err().to_string();
        assert!(e.contains("tiles") && e.contains("CRC"), "{e}");
        std::fs::write(&path, b"RFCKPT2\nxxxxxxxx").unwrap();
        let e = TileFile::open(&path).unwrap_err().to_string();
        assert!(e.contains("not a rayfarm tile file"), "{e}");
    }
}
