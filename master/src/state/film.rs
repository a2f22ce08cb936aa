//! A job's film as the master holds it: tiles in memory while blocks can still reach
//! them, handed to the data dir's writer and let go of once final.
//!
//! A tile is *final* when every sample of every pixel in it is merged: then no block
//! will reach it again, so the writer keeps it (`crate::tiles`) and memory holds
//! nothing of it. Only a job whose samples per pixel are known from the start (a
//! uniform one) has final tiles; an adaptive job's tiles stay until it ends. Tiles
//! merged into since they were last handed to the writer are *dirty*: a checkpoint
//! takes copies of them (shared, not copied, until merged into again). Pure state: the
//! caller sends what it takes to the writer; nothing here touches the disk.

use std::collections::BTreeSet;
use std::sync::Arc;

use rayfarm_core::film::Tile;
use rayfarm_core::{FilmRead, PixelBlock, PixelSums, TileFilm, TileGrid};

/// A job's film and what of it is where.
#[derive(Clone, Debug)]
pub(crate) struct JobFilm {
    tiles: TileFilm,
    /// Samples merged into each tile.
    merged: Vec<u64>,
    /// Samples per pixel that make a tile final; `None` when none is before the end.
    final_spp: Option<u32>,
    /// Tiles taken out as final (the writer has them, or a released film's).
    gone: Vec<bool>,
    /// Tiles merged into since they were last taken or copied.
    dirty: BTreeSet<usize>,
    /// Blocks merged since the dirty tiles were last copied.
    merges_since_copy: u32,
    /// Let go of as a whole (a finished job's, beyond the finished films' budget).
    released: bool,
}

/// What a film's tiles are, for reading it out (images, reports) outside the state's
/// lock: the tiles in memory (shared) and which are with the writer.
#[derive(Clone, Debug)]
pub(crate) struct FilmSnapshot {
    pub(crate) grid: Arc<TileGrid>,
    /// Tiles in memory.
    pub(crate) tiles: Vec<Option<Tile>>,
    /// Tiles in the job's tile file.
    pub(crate) on_disk: Vec<bool>,
    /// Samples merged into each tile: what a copy read from the file must hold.
    pub(crate) merged: Vec<u64>,
}

impl JobFilm {
    /// A film on `grid` with nothing merged; tiles become final at `final_spp` samples
    /// per pixel, if given.
    pub(crate) fn new(grid: TileGrid, final_spp: Option<u32>) -> Self {
        let n = grid.len();
        Self {
            tiles: TileFilm::new(Arc::new(grid)),
            merged: vec![0; n],
            final_spp,
            gone: vec![false; n],
            dirty: BTreeSet::new(),
            merges_since_copy: 0,
            released: false,
        }
    }

    /// A finished film kept whole in memory (all its tiles held, none final).
    pub(crate) fn kept(tiles: TileFilm) -> Self {
        let n = tiles.grid().len();
        Self {
            tiles,
            merged: vec![0; n],
            final_spp: None,
            gone: vec![false; n],
            dirty: BTreeSet::new(),
            merges_since_copy: 0,
            released: false,
        }
    }

    /// Whether some of its tiles are in the data dir only.
    pub(crate) fn has_tiles_on_disk(&self) -> bool {
        self.gone.contains(&true)
    }

    /// Lets go of everything (the images on disk remain).
    pub(crate) fn release(&mut self) {
        *self = Self::released_film();
    }

    /// A film let go of (an ended job's, after a restart).
    pub(crate) fn released_film() -> Self {
        let mut f = Self::new(TileGrid::regular(1, 1), None);
        f.released = true;
        f
    }

    /// Merges a recovered block into the tiles `into` accepts (those whose stored copy
    /// is older), without counting it (the counts come from the committed buckets).
    /// The tiles it merges into are dirty: their copy in the tile file lacks the block,
    /// so the next checkpoint must write them (the journal may not keep the block past it).
    pub(crate) fn merge_recovered(
        &mut self,
        block: &PixelBlock,
        into: impl Fn(usize) -> bool,
    ) -> Result<(), String> {
        let grid = self.tiles.grid().clone();
        let touched: Vec<usize> = grid
            .tiles_in(block.bucket.rect)
            .filter(|&i| into(i))
            .collect();
        self.tiles
            .merge_where(block, |i| touched.contains(&i))
            .map_err(|e| e.to_string())?;
        self.dirty.extend(touched);
        Ok(())
    }

    /// Whether it was let go of.
    pub(crate) fn released(&self) -> bool {
        self.released
    }

    /// How it is cut.
    pub(crate) fn grid(&self) -> &Arc<TileGrid> {
        self.tiles.grid()
    }

    /// The tiles held in memory, as a film (for the adaptive planner: an adaptive job's
    /// tiles are never final, so this is all of it).
    pub(crate) fn held(&self) -> &TileFilm {
        &self.tiles
    }

    /// Width in pixels.
    pub(crate) fn width(&self) -> u32 {
        self.tiles.width()
    }

    /// Height in pixels.
    pub(crate) fn height(&self) -> u32 {
        self.tiles.height()
    }

    /// Merges a block; returns the tiles it made final. Refuses (changing nothing) a
    /// block that does not fit or reaches a final tile.
    pub(crate) fn merge(&mut self, block: &PixelBlock) -> Result<Vec<usize>, String> {
        let r = block.bucket.rect;
        let grid = self.tiles.grid().clone();
        if let Some(i) = grid.tiles_in(r).find(|&i| self.gone[i]) {
            return Err(format!(
                "{r:?} reaches tile {:?}, which holds all its samples already",
                grid.rect(i)
            ));
        }
        self.tiles.merge(block).map_err(|e| e.to_string())?;
        self.merges_since_copy += 1;
        let per_pixel = block.bucket.samples.len() as u64;
        let mut finals = Vec::new();
        for i in grid.tiles_in(r) {
            let t = grid.rect(i);
            let w = (r.x1.min(t.x1) - r.x0.max(t.x0)) as u64;
            let h = (r.y1.min(t.y1) - r.y0.max(t.y0)) as u64;
            self.merged[i] += w * h * per_pixel;
            self.dirty.insert(i);
            if self
                .final_spp
                .is_some_and(|spp| self.merged[i] >= t.area() * spp as u64)
            {
                finals.push(i);
            }
        }
        Ok(finals)
    }

    /// Takes out final tile `i` for the writer: it is no longer held here.
    pub(crate) fn take_final(&mut self, i: usize) -> Option<Tile> {
        self.dirty.remove(&i);
        self.gone[i] = true;
        self.tiles.take(i)
    }

    /// Holds final tile `i` again (the writer could not keep it).
    pub(crate) fn put_back(&mut self, i: usize, tile: Tile) {
        if self.gone[i] && self.tiles.put(i, tile).is_ok() {
            self.gone[i] = false;
        }
    }

    /// Copies (shared) of the tiles merged into since the last call, for a checkpoint.
    pub(crate) fn take_dirty(&mut self) -> Vec<(usize, Tile)> {
        self.merges_since_copy = 0;
        std::mem::take(&mut self.dirty)
            .into_iter()
            .filter_map(|i| Some((i, self.tiles.tile(i)?.clone())))
            .collect()
    }

    /// Blocks merged since [`JobFilm::take_dirty`].
    pub(crate) fn merges_since_copy(&self) -> u32 {
        self.merges_since_copy
    }

    /// Bytes of the dirty tiles.
    pub(crate) fn dirty_bytes(&self) -> u64 {
        let px: u64 = self.dirty.iter().map(|&i| self.grid().rect(i).area()).sum();
        px * std::mem::size_of::<PixelSums>() as u64
    }

    /// Bytes of sums held in memory.
    pub(crate) fn resident_bytes(&self) -> u64 {
        self.tiles.resident_bytes()
    }

    /// Bytes of the whole film, as if every tile were held.
    pub(crate) fn full_bytes(&self) -> u64 {
        film_bytes(self.width(), self.height())
    }

    /// What to read it out from, without the lock.
    pub(crate) fn snapshot(&self) -> FilmSnapshot {
        let n = self.grid().len();
        FilmSnapshot {
            grid: self.grid().clone(),
            tiles: (0..n).map(|i| self.tiles.tile(i).cloned()).collect(),
            on_disk: self.gone.clone(),
            merged: self.merged.clone(),
        }
    }

    /// Puts a recovered tile back: held, or (`gone`) in the tile file; its samples
    /// merged counted either way.
    pub(crate) fn restore(&mut self, i: usize, tile: Option<Tile>, samples: u64, gone: bool) {
        self.merged[i] = samples;
        self.gone[i] = gone;
        if let Some(t) = tile {
            let _ = self.tiles.put(i, t);
        }
    }

    /// Whether tile `i` would be final holding `samples`.
    pub(crate) fn final_at(&self, i: usize, samples: u64) -> bool {
        self.final_spp
            .is_some_and(|spp| samples >= self.grid().rect(i).area() * spp as u64)
    }

    /// Whether tile `i` is complete.
    pub(crate) fn is_final(&self, i: usize) -> bool {
        self.final_at(i, self.merged[i])
    }

    /// The tiles held in memory that are final (after a recovery, to hand them to the
    /// writer).
    pub(crate) fn held_finals(&self) -> Vec<usize> {
        (0..self.merged.len())
            .filter(|&i| self.tiles.tile(i).is_some() && self.is_final(i))
            .collect()
    }
}

/// Bytes of sums a `width × height` film holds in full (144 a pixel: 136 of sums,
/// aligned).
pub(crate) fn film_bytes(width: u32, height: u32) -> u64 {
    width as u64 * height as u64 * std::mem::size_of::<PixelSums>() as u64
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayfarm_core::{Bucket, Rect, SampleRange};

    fn block(rect: Rect, samples: SampleRange) -> PixelBlock {
        let mut b = PixelBlock::new(Bucket { rect, samples });
        for p in &mut b.pixels {
            for _ in samples.start..samples.end {
                p.add_sample([0.5, 0.25, 1.0], 1.0);
            }
        }
        b
    }

    #[test]
    fn a_tile_is_final_once_all_its_samples_are_merged_and_is_then_let_go() {
        let buckets: Vec<Bucket> = Rect::full(200, 100)
            .grid(2, 1)
            .into_iter()
            .map(|rect| Bucket {
                rect,
                samples: SampleRange::all(4),
            })
            .collect();
        let mut f = JobFilm::new(TileGrid::of_buckets(200, 100, &buckets), Some(4));
        let left = buckets[0].rect;
        // The top rows, then the samples of the rest in two ranges.
        let top = Rect { y1: 40, ..left };
        let rest = Rect { y0: 40, ..left };
        assert!(
            f.merge(&block(top, SampleRange::all(4)))
                .unwrap()
                .is_empty()
        );
        assert!(
            f.merge(&block(rest, SampleRange { start: 0, end: 1 }))
                .unwrap()
                .is_empty()
        );
        let finals = f
            .merge(&block(rest, SampleRange { start: 1, end: 4 }))
            .unwrap();
        assert_eq!(finals, vec![0]);
        assert!(f.is_final(0) && !f.is_final(1));
        let t = f.take_final(0).unwrap();
        assert_eq!(t[0].samples, 4);
        assert_eq!(f.resident_bytes(), 0);
        // Nothing more may reach it.
        assert!(f.merge(&block(top, SampleRange::all(1))).is_err());
        assert!(f.snapshot().on_disk[0]);
    }

    #[test]
    fn dirty_tiles_are_copied_once_and_an_adaptive_film_has_no_final_tile() {
        let mut f = JobFilm::new(TileGrid::regular(256, 128), None);
        let b = block(Rect::full(200, 10), SampleRange::all(2));
        assert!(f.merge(&b).unwrap().is_empty());
        assert_eq!(
            f.dirty_bytes(),
            2 * 128 * 128 * std::mem::size_of::<PixelSums>() as u64
        );
        let d = f.take_dirty();
        assert_eq!(d.iter().map(|t| t.0).collect::<Vec<_>>(), [0, 1]);
        assert!(f.take_dirty().is_empty());
        assert_eq!(f.dirty_bytes(), 0);
    }
}
