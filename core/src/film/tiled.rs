//! A film held by tiles, each allocated when a block first reaches it: what the master
//! accumulates a job into.
//!
//! A [`TileGrid`] cuts the image into rectangles along every edge of the job's buckets
//! (and no wider or taller than [`MAX_TILE_SIDE`]), so that a bucket covers whole
//! tiles and a tile is complete once its bucket is merged. A [`TileFilm`] holds one
//! optional tile per cell: an unrendered tile costs nothing, and a tile can be taken
//! out (to be kept elsewhere, say on disk) and put back. Tiles are shared
//! (`Arc`, copied on write), so a snapshot of the film for writing it out costs no
//! copy while merging goes on. Merging is [`Film::merge`]'s exact integer addition, so
//! a tiled film and a dense one of the same blocks hold the same sums bit for bit.
//! This module owns the geometry and the arithmetic; where tiles live is the caller's.

use std::sync::Arc;

use super::{Film, FilmError, FilmRead, PixelBlock, PixelSums, Rect, check_block_shape};

/// Widest and tallest a tile is cut: 128 × 128 pixels of sums are 2.2 MB, and a row of
/// such tiles across an 8K image 134 MB (what writing the image out reads at a time).
pub const MAX_TILE_SIDE: u32 = 128;

/// Most tiles a grid made from buckets may have; beyond, its tiles are regular squares
/// of [`MAX_TILE_SIDE`] (still correct, only no longer one bucket's each).
const MAX_CELLS: usize = 1 << 20;

/// A cut of a `width × height` image into rectangles, along `xs` and `ys`.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct TileGrid {
    /// Column edges, strictly increasing from 0 to the width.
    xs: Vec<u32>,
    /// Row edges, strictly increasing from 0 to the height.
    ys: Vec<u32>,
}

/// `[0, len)` cut at `edges` (those inside it), then every span longer than
/// [`MAX_TILE_SIDE`] cut evenly into spans no longer than that.
fn cuts(len: u32, edges: impl IntoIterator<Item = u32>) -> Vec<u32> {
    let mut e: Vec<u32> = edges.into_iter().filter(|&x| x > 0 && x < len).collect();
    e.extend([0, len]);
    e.sort_unstable();
    e.dedup();
    let mut out = vec![0];
    for w in e.windows(2) {
        let (a, b) = (w[0], w[1]);
        let n = (b - a).div_ceil(MAX_TILE_SIDE);
        out.extend((1..=n).map(|i| a + ((b - a) as u64 * i as u64 / n as u64) as u32));
    }
    out
}

impl TileGrid {
    /// Square tiles of [`MAX_TILE_SIDE`] (edge tiles clipped).
    pub fn regular(width: u32, height: u32) -> Self {
        Self {
            xs: cuts(width.max(1), []),
            ys: cuts(height.max(1), []),
        }
    }

    /// The tiles cut by every edge of `buckets` (clipped to the image): each bucket then
    /// covers whole tiles. Regular squares when that would make more than a million tiles.
    pub fn of_buckets<'a>(
        width: u32,
        height: u32,
        buckets: impl IntoIterator<Item = &'a super::Bucket> + Clone,
    ) -> Self {
        let (w, h) = (width.max(1), height.max(1));
        let xs = cuts(
            w,
            buckets
                .clone()
                .into_iter()
                .flat_map(|b| [b.rect.x0, b.rect.x1]),
        );
        let ys = cuts(h, buckets.into_iter().flat_map(|b| [b.rect.y0, b.rect.y1]));
        if (xs.len() - 1).saturating_mul(ys.len() - 1) > MAX_CELLS {
            return Self::regular(w, h);
        }
        Self { xs, ys }
    }

    /// A grid of the given edges, as read back from a file; `None` unless both run
    /// strictly upwards from 0, to `width` and `height`.
    pub fn from_edges(width: u32, height: u32, xs: Vec<u32>, ys: Vec<u32>) -> Option<Self> {
        let ok = |e: &[u32], len: u32| {
            e.len() >= 2 && e[0] == 0 && e[e.len() - 1] == len && e.windows(2).all(|w| w[0] < w[1])
        };
        (ok(&xs, width) && ok(&ys, height)).then_some(Self { xs, ys })
    }

    /// Column edges.
    pub fn xs(&self) -> &[u32] {
        &self.xs
    }

    /// Row edges.
    pub fn ys(&self) -> &[u32] {
        &self.ys
    }

    /// Image width.
    pub fn width(&self) -> u32 {
        self.xs[self.xs.len() - 1]
    }

    /// Image height.
    pub fn height(&self) -> u32 {
        self.ys[self.ys.len() - 1]
    }

    /// Tiles across.
    pub fn columns(&self) -> usize {
        self.xs.len() - 1
    }

    /// Rows of tiles.
    pub fn rows(&self) -> usize {
        self.ys.len() - 1
    }

    /// Number of tiles.
    pub fn len(&self) -> usize {
        self.columns() * self.rows()
    }

    /// Whether the grid has no tiles (never: an image has at least one pixel).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Tile `i`'s rectangle (row-major numbering).
    pub fn rect(&self, i: usize) -> Rect {
        let (cx, cy) = (i % self.columns(), i / self.columns());
        Rect {
            x0: self.xs[cx],
            x1: self.xs[cx + 1],
            y0: self.ys[cy],
            y1: self.ys[cy + 1],
        }
    }

    /// Pixels of the largest tile.
    pub fn max_tile_area(&self) -> u64 {
        let span = |e: &[u32]| e.windows(2).map(|w| w[1] - w[0]).max().unwrap_or(0) as u64;
        span(&self.xs) * span(&self.ys)
    }

    /// Row `band`'s tiles: their first index and the rows `[y0, y1)` they span.
    pub fn band(&self, band: usize) -> (usize, u32, u32) {
        (band * self.columns(), self.ys[band], self.ys[band + 1])
    }

    /// The tiles `r` overlaps (with at least one pixel), row-major.
    pub fn tiles_in(&self, r: Rect) -> impl Iterator<Item = usize> + '_ {
        // The span of edges e[k] with e[k] < hi and e[k + 1] > lo.
        let span = |e: &[u32], lo: u32, hi: u32| {
            let first = e.partition_point(|&x| x <= lo).saturating_sub(1);
            let end = e.partition_point(|&x| x < hi).min(e.len() - 1);
            first..end.max(first)
        };
        let (cols, rows) = if r.area() == 0 {
            (0..0, 0..0)
        } else {
            (span(&self.xs, r.x0, r.x1), span(&self.ys, r.y0, r.y1))
        };
        let n = self.columns();
        rows.flat_map(move |cy| cols.clone().map(move |cx| cy * n + cx))
    }
}

/// One tile's sums, row-major over its rectangle. Shared: copied when merged into
/// while someone else holds it.
pub type Tile = Arc<Vec<PixelSums>>;

/// The film, by tiles. Tiles nothing was merged into (or that were taken out) read as
/// zero sums.
#[derive(Clone, Debug)]
pub struct TileFilm {
    grid: Arc<TileGrid>,
    tiles: Vec<Option<Tile>>,
}

impl TileFilm {
    /// A film on `grid` with nothing merged and nothing allocated.
    pub fn new(grid: Arc<TileGrid>) -> Self {
        Self {
            tiles: vec![None; grid.len()],
            grid,
        }
    }

    /// How it is cut.
    pub fn grid(&self) -> &Arc<TileGrid> {
        &self.grid
    }

    /// Adds a block's sums, allocating the tiles it reaches first. Exact, as
    /// [`Film::merge`]; checks the block's shape first and leaves the film unchanged
    /// when it is wrong.
    pub fn merge(&mut self, block: &PixelBlock) -> Result<(), FilmError> {
        self.merge_where(block, |_| true)
    }

    /// [`TileFilm::merge`] into the tiles `into` accepts only (a recovered film's tiles
    /// whose stored copy is older than the block, say).
    pub fn merge_where(
        &mut self,
        block: &PixelBlock,
        into: impl Fn(usize) -> bool,
    ) -> Result<(), FilmError> {
        let r = block.bucket.rect;
        check_block_shape(block, self.grid.width(), self.grid.height())?;
        let bw = r.width() as usize;
        let grid = self.grid.clone();
        for i in grid.tiles_in(r).filter(|&i| into(i)) {
            let t = grid.rect(i);
            let (x0, x1) = (r.x0.max(t.x0), r.x1.min(t.x1));
            let tw = t.width() as usize;
            let tile = self.tiles[i]
                .get_or_insert_with(|| Arc::new(vec![PixelSums::ZERO; t.area() as usize]));
            let tile = Arc::make_mut(tile);
            let n = (x1 - x0) as usize;
            for y in r.y0.max(t.y0)..r.y1.min(t.y1) {
                let src = (y - r.y0) as usize * bw + (x0 - r.x0) as usize;
                let dst = (y - t.y0) as usize * tw + (x0 - t.x0) as usize;
                for (d, s) in tile[dst..dst + n]
                    .iter_mut()
                    .zip(&block.pixels[src..src + n])
                {
                    d.merge(s);
                }
            }
        }
        Ok(())
    }

    /// Tile `i`, if it is held here.
    pub fn tile(&self, i: usize) -> Option<&Tile> {
        self.tiles.get(i)?.as_ref()
    }

    /// Takes tile `i` out (it reads as zero sums here afterwards).
    pub fn take(&mut self, i: usize) -> Option<Tile> {
        self.tiles.get_mut(i)?.take()
    }

    /// Puts tile `i` (back) in, replacing what is there; fails, leaving the film as it
    /// was, when its length is not its rectangle's area.
    pub fn put(&mut self, i: usize, tile: Tile) -> Result<(), FilmError> {
        let rect = self.grid.rect(i);
        if tile.len() as u64 != rect.area() {
            return Err(FilmError::WrongSize {
                rect,
                got: tile.len(),
                expected: rect.area() as usize,
            });
        }
        self.tiles[i] = Some(tile);
        Ok(())
    }

    /// Bytes of sums held here (the tiles allocated and not taken out).
    pub fn resident_bytes(&self) -> u64 {
        let n: usize = self.tiles.iter().flatten().map(|t| t.len()).sum();
        n as u64 * std::mem::size_of::<PixelSums>() as u64
    }

    /// The same sums as one dense film (tiles not held here read as zero).
    pub fn to_film(&self) -> Film {
        let mut film = Film::new(self.grid.width(), self.grid.height());
        for (i, tile) in self.tiles.iter().enumerate() {
            if let Some(t) = tile {
                let rect = self.grid.rect(i);
                film.merge(&PixelBlock {
                    bucket: super::Bucket {
                        rect,
                        samples: super::SampleRange::all(1),
                    },
                    pixels: t.to_vec(),
                })
                .expect("a tile lies inside its film");
            }
        }
        film
    }
}

impl FilmRead for TileFilm {
    fn width(&self) -> u32 {
        self.grid.width()
    }

    fn height(&self) -> u32 {
        self.grid.height()
    }

    fn pixel(&self, x: u32, y: u32) -> &PixelSums {
        let (cx, cy) = (
            self.grid.xs.partition_point(|&e| e <= x) - 1,
            self.grid.ys.partition_point(|&e| e <= y) - 1,
        );
        let i = cy * self.grid.columns() + cx;
        match &self.tiles[i] {
            Some(t) => {
                let r = self.grid.rect(i);
                &t[((y - r.y0) * r.width() + (x - r.x0)) as usize]
            }
            None => &PixelSums::ZERO,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::film::{Bucket, SampleRange};

    fn block(rect: Rect, samples: SampleRange) -> PixelBlock {
        let mut b = PixelBlock::new(Bucket { rect, samples });
        for y in rect.y0..rect.y1 {
            for x in rect.x0..rect.x1 {
                for s in samples.start..samples.end {
                    let v = ((x * 7 + y * 13 + s * 31) % 97) as f32 / 9.7;
                    b.pixel_mut(x, y)
                        .add_sample([v, 0.5 * v, 1.0 / (v + 0.1)], 1.0);
                }
            }
        }
        b
    }

    fn rect(x0: u32, y0: u32, x1: u32, y1: u32) -> Rect {
        Rect { x0, y0, x1, y1 }
    }

    #[test]
    fn a_grid_of_buckets_cuts_at_their_edges_and_no_wider_than_the_most() {
        let buckets: Vec<Bucket> = Rect::full(300, 100)
            .grid(3, 2)
            .into_iter()
            .map(|rect| Bucket {
                rect,
                samples: SampleRange::all(4),
            })
            .collect();
        let g = TileGrid::of_buckets(300, 100, &buckets);
        assert_eq!(g.xs(), &[0, 100, 200, 300]);
        assert_eq!(g.ys(), &[0, 50, 100]);
        // Every bucket is a union of whole tiles.
        for b in &buckets {
            let area: u64 = g.tiles_in(b.rect).map(|i| g.rect(i).area()).sum();
            assert_eq!(area, b.rect.area());
            assert!(g.tiles_in(b.rect).all(|i| g.rect(i).within(&b.rect)));
        }
        let wide = TileGrid::of_buckets(1000, 10, &[]);
        assert_eq!(wide.columns(), 8);
        assert!(wide.xs().windows(2).all(|w| w[1] - w[0] <= MAX_TILE_SIDE));
        assert_eq!(g.tiles_in(rect(0, 0, 0, 10)).count(), 0);
        assert_eq!(
            g.tiles_in(rect(99, 49, 101, 51)).collect::<Vec<_>>(),
            [0, 1, 3, 4]
        );
    }

    #[test]
    fn edges_read_back_only_when_they_cut_the_image() {
        assert!(TileGrid::from_edges(10, 5, vec![0, 4, 10], vec![0, 5]).is_some());
        assert!(TileGrid::from_edges(10, 5, vec![0, 4, 4, 10], vec![0, 5]).is_none());
        assert!(TileGrid::from_edges(10, 5, vec![0, 11], vec![0, 5]).is_none());
        assert!(TileGrid::from_edges(10, 5, vec![1, 10], vec![0, 5]).is_none());
        assert!(TileGrid::from_edges(10, 5, vec![0, 10], vec![]).is_none());
    }

    #[test]
    fn a_tiled_film_holds_a_dense_films_sums_bit_for_bit() {
        let (w, h) = (150, 70);
        let g = Arc::new(TileGrid::of_buckets(w, h, &[]));
        let mut tiled = TileFilm::new(g);
        let mut dense = Film::new(w, h);
        // Blocks across tile edges, in sample ranges, merged in some order.
        for (r, s) in [
            (rect(0, 0, 150, 70), SampleRange { start: 0, end: 2 }),
            (rect(100, 10, 140, 69), SampleRange { start: 2, end: 3 }),
            (rect(3, 60, 131, 70), SampleRange { start: 2, end: 5 }),
        ] {
            let b = block(r, s);
            tiled.merge(&b).unwrap();
            dense.merge(&b).unwrap();
        }
        assert_eq!(tiled.to_film(), dense);
        for (x, y) in [(0, 0), (149, 69), (128, 64), (127, 63)] {
            assert_eq!(FilmRead::pixel(&tiled, x, y), dense.pixel(x, y));
        }
    }

    #[test]
    fn nothing_is_allocated_before_a_block_and_tiles_come_and_go() {
        let g = Arc::new(TileGrid::regular(512, 512));
        let mut f = TileFilm::new(g.clone());
        assert_eq!(f.resident_bytes(), 0);
        f.merge(&block(rect(0, 0, 10, 10), SampleRange::all(1)))
            .unwrap();
        assert_eq!(
            f.resident_bytes(),
            g.rect(0).area() * std::mem::size_of::<PixelSums>() as u64
        );
        let t = f.take(0).unwrap();
        assert_eq!(
            (f.resident_bytes(), FilmRead::pixel(&f, 1, 1).samples),
            (0, 0)
        );
        // A snapshot shares the tile; a merge afterwards copies it, leaving the snapshot be.
        f.put(0, t.clone()).unwrap();
        f.merge(&block(rect(0, 0, 1, 1), SampleRange::all(1)))
            .unwrap();
        assert_eq!(t[0].samples, 1);
        assert_eq!(f.tile(0).unwrap()[0].samples, 2);
        assert!(f.put(1, Arc::new(vec![PixelSums::ZERO; 3])).is_err());
    }

    #[test]
    fn a_bad_block_is_refused_and_changes_nothing() {
        let mut f = TileFilm::new(Arc::new(TileGrid::regular(8, 8)));
        let out = block(rect(4, 4, 9, 8), SampleRange::all(1));
        assert!(matches!(f.merge(&out), Err(FilmError::OutOfBounds { .. })));
        let mut short = block(rect(0, 0, 2, 2), SampleRange::all(1));
        short.pixels.pop();
        assert!(matches!(f.merge(&short), Err(FilmError::WrongSize { .. })));
        assert_eq!(f.resident_bytes(), 0);
    }
}
