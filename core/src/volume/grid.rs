//! Regular grids of a medium's box: sampled values (pbrt-v4's `SampledGrid`: samples at
//! cell centres of the unit cube, trilinear between them, zero outside) and the majorant
//! grid (pbrt-v4's `MajorantGrid`: the largest value each of `res³` cells can take) with
//! the 3D DDA that walks a ray through it, one majorant segment per cell.
//!
//! Owns the lookups in the box's unit-cube coordinates and the walk; which values a
//! medium's cells bound and what multiplies them is the medium's ([`super::media`]). It
//! must not know about spectra or rays beyond an origin and a direction.

use glam::Vec3A;

use super::tracking::Segment;
use crate::description::Rgb;

/// Values on an `n[0] × n[1] × n[2]` grid of samples over the unit cube, x fastest.
#[derive(Clone, Debug)]
pub struct SampledGrid<T> {
    n: [u32; 3],
    values: Vec<T>,
}

/// The eight samples around a lookup point and the weights between them.
struct Corners {
    /// Index of the lowest corner sample on each axis (may be −1 or n − 1).
    i: [i64; 3],
    /// Fraction towards the next sample on each axis.
    f: [f32; 3],
}

impl<T> SampledGrid<T> {
    /// A grid of `n` samples per axis; `values.len()` must be their product.
    pub fn new(n: [u32; 3], values: Vec<T>) -> Self {
        assert_eq!(
            values.len() as u64,
            n.iter().map(|&v| v as u64).product::<u64>(),
            "a grid's values must fill it"
        );
        Self { n, values }
    }

    #[inline]
    fn corners(&self, u: Vec3A) -> Corners {
        let s = [
            u.x * self.n[0] as f32 - 0.5,
            u.y * self.n[1] as f32 - 0.5,
            u.z * self.n[2] as f32 - 0.5,
        ];
        let fl = s.map(f32::floor);
        Corners {
            i: fl.map(|v| v as i64),
            f: [s[0] - fl[0], s[1] - fl[1], s[2] - fl[2]],
        }
    }

    #[inline]
    fn sample(&self, x: i64, y: i64, z: i64) -> Option<&T> {
        let [nx, ny, nz] = self.n.map(i64::from);
        if x < 0 || y < 0 || z < 0 || x >= nx || y >= ny || z >= nz {
            return None;
        }
        Some(&self.values[((z * ny + y) * nx + x) as usize])
    }

    /// The value at unit-cube point `u`, each sample turned into lanes by `f` (zero for
    /// samples outside the grid) and interpolated trilinearly.
    #[inline]
    pub fn lookup_with(&self, u: Vec3A, f: impl Fn(&T) -> Rgb) -> Rgb {
        let c = self.corners(u);
        let v = |dx: i64, dy: i64, dz: i64| {
            self.sample(c.i[0] + dx, c.i[1] + dy, c.i[2] + dz)
                .map_or(Rgb::ZERO, &f)
        };
        let lerp = |t: f32, a: Rgb, b: Rgb| (1.0 - t) * a + t * b;
        let z0 = lerp(
            c.f[1],
            lerp(c.f[0], v(0, 0, 0), v(1, 0, 0)),
            lerp(c.f[0], v(0, 1, 0), v(1, 1, 0)),
        );
        let z1 = lerp(
            c.f[1],
            lerp(c.f[0], v(0, 0, 1), v(1, 0, 1)),
            lerp(c.f[0], v(0, 1, 1), v(1, 1, 1)),
        );
        lerp(c.f[2], z0, z1)
    }

    /// The largest `f` of the samples that weigh in anywhere in the unit-cube box
    /// `lo`–`hi` (0 when none does).
    pub fn max_in(&self, lo: Vec3A, hi: Vec3A, f: impl Fn(&T) -> f32) -> f32 {
        let a = self.corners(lo).i;
        let b = self.corners(hi).i;
        let mut m = 0.0f32;
        for z in a[2].max(0)..=(b[2] + 1).min(self.n[2] as i64 - 1) {
            for y in a[1].max(0)..=(b[1] + 1).min(self.n[1] as i64 - 1) {
                for x in a[0].max(0)..=(b[0] + 1).min(self.n[0] as i64 - 1) {
                    if let Some(v) = self.sample(x, y, z) {
                        m = m.max(f(v));
                    }
                }
            }
        }
        m
    }
}

impl SampledGrid<f32> {
    /// The scalar value at unit-cube point `u`.
    #[inline]
    pub fn lookup(&self, u: Vec3A) -> f32 {
        let c = self.corners(u);
        let v = |dx: i64, dy: i64, dz: i64| {
            self.sample(c.i[0] + dx, c.i[1] + dy, c.i[2] + dz)
                .copied()
                .unwrap_or(0.0)
        };
        let lerp = |t: f32, a: f32, b: f32| (1.0 - t) * a + t * b;
        let z0 = lerp(
            c.f[1],
            lerp(c.f[0], v(0, 0, 0), v(1, 0, 0)),
            lerp(c.f[0], v(0, 1, 0), v(1, 1, 0)),
        );
        let z1 = lerp(
            c.f[1],
            lerp(c.f[0], v(0, 0, 1), v(1, 0, 1)),
            lerp(c.f[0], v(0, 1, 1), v(1, 1, 1)),
        );
        lerp(c.f[2], z0, z1)
    }
}

/// The largest value each of `res³` cells of the unit cube can take.
#[derive(Clone, Debug)]
pub struct MajorantGrid {
    res: [u32; 3],
    cells: Vec<f32>,
}

impl MajorantGrid {
    /// A grid of `res` cells per axis, each the bound `bound(lo, hi)` gives for its
    /// unit-cube box.
    pub fn new(res: [u32; 3], mut bound: impl FnMut(Vec3A, Vec3A) -> f32) -> Self {
        let mut cells = Vec::with_capacity((res[0] * res[1] * res[2]) as usize);
        let r = Vec3A::new(res[0] as f32, res[1] as f32, res[2] as f32);
        for z in 0..res[2] {
            for y in 0..res[1] {
                for x in 0..res[0] {
                    let c = Vec3A::new(x as f32, y as f32, z as f32);
                    cells.push(bound(c / r, (c + 1.0) / r));
                }
            }
        }
        Self { res, cells }
    }

    /// One cell for the whole box: a single majorant (what the grid is checked against).
    pub fn single(max: f32) -> Self {
        Self {
            res: [1, 1, 1],
            cells: vec![max],
        }
    }

    /// The largest cell.
    pub fn max(&self) -> f32 {
        self.cells.iter().fold(0.0, |m, &v| m.max(v))
    }

    #[inline]
    fn at(&self, v: [i32; 3]) -> f32 {
        let [rx, ry, _] = self.res.map(|r| r as usize);
        self.cells[v[0] as usize + rx * (v[1] as usize + ry * v[2] as usize)]
    }

    /// The cells the ray `o + t·d` (unit-cube coordinates) crosses for `t` in
    /// [`t0`, `t1`] (the part inside the cube), each as a segment whose majorant is
    /// `sigma_t` times the cell's bound.
    pub fn walk(&self, o: Vec3A, d: Vec3A, t0: f32, t1: f32, sigma_t: Rgb) -> Dda<'_> {
        let p = o + d * t0;
        let mut dda = Dda {
            grid: self,
            sigma_t,
            t: t0,
            t_end: t1,
            next: [0.0; 3],
            delta: [0.0; 3],
            step: [0; 3],
            limit: [0; 3],
            voxel: [0; 3],
        };
        for a in 0..3 {
            let res = self.res[a] as i32;
            let v = ((p[a] * res as f32) as i32).clamp(0, res - 1);
            dda.voxel[a] = v;
            // A zero direction (either sign) never crosses a plane on this axis.
            let da = if d[a] == 0.0 { 0.0 } else { d[a] };
            dda.delta[a] = 1.0 / (da.abs() * res as f32);
            if da >= 0.0 {
                let next = (v + 1) as f32 / res as f32;
                dda.next[a] = t0 + (next - p[a]) / da;
                dda.step[a] = 1;
                dda.limit[a] = res;
            } else {
                let next = v as f32 / res as f32;
                dda.next[a] = t0 + (next - p[a]) / da;
                dda.step[a] = -1;
                dda.limit[a] = -1;
            }
            if dda.next[a].is_nan() {
                dda.next[a] = f32::INFINITY;
            }
        }
        dda
    }
}

/// A ray's walk through a [`MajorantGrid`], cell by cell.
#[derive(Clone, Debug)]
pub struct Dda<'a> {
    grid: &'a MajorantGrid,
    sigma_t: Rgb,
    t: f32,
    t_end: f32,
    next: [f32; 3],
    delta: [f32; 3],
    step: [i32; 3],
    limit: [i32; 3],
    voxel: [i32; 3],
}

impl Iterator for Dda<'_> {
    type Item = Segment;

    #[inline]
    fn next(&mut self) -> Option<Segment> {
        if self.t >= self.t_end {
            return None;
        }
        let n = self.next;
        let axis = if n[0] < n[1] {
            if n[0] < n[2] { 0 } else { 2 }
        } else if n[1] < n[2] {
            1
        } else {
            2
        };
        let exit = self.t_end.min(n[axis]);
        let seg = Segment {
            t0: self.t,
            t1: exit,
            sigma_maj: self.sigma_t * self.grid.at(self.voxel),
        };
        self.t = if n[axis] > self.t_end {
            self.t_end
        } else {
            exit
        };
        self.voxel[axis] += self.step[axis];
        if self.voxel[axis] == self.limit[axis] {
            self.t = self.t_end;
        }
        self.next[axis] += self.delta[axis];
        Some(seg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_grid_is_trilinear_between_cell_centres_and_fades_to_zero_outside() {
        // Two samples along x: centres at u = 0.25 and 0.75.
        let g = SampledGrid::new([2, 1, 1], vec![1.0f32, 3.0]);
        let at = |x: f32| g.lookup(Vec3A::new(x, 0.5, 0.5));
        assert_eq!(at(0.25), 1.0);
        assert_eq!(at(0.75), 3.0);
        assert_eq!(at(0.5), 2.0);
        assert_eq!(at(0.875), 0.75 * 3.0);
        assert_eq!(g.lookup(Vec3A::new(0.25, 0.5, 0.75)), 0.75);
        assert_eq!(at(-0.5), 0.0);
        // Below u = 0.25 only the first sample weighs in; past it the second does.
        assert_eq!(
            g.max_in(Vec3A::ZERO, Vec3A::new(0.2, 1.0, 1.0), |v| *v),
            1.0
        );
        assert_eq!(
            g.max_in(Vec3A::ZERO, Vec3A::new(0.3, 1.0, 1.0), |v| *v),
            3.0
        );
    }

    #[test]
    fn the_walk_covers_the_span_cell_by_cell_in_order() {
        let g = MajorantGrid::new([4, 4, 4], |lo, _| lo.x * 4.0 + 1.0);
        let d = Vec3A::new(1.0, 0.3, -0.2).normalize();
        let o = Vec3A::new(0.01, 0.4, 0.6);
        let t1 = 0.9;
        let segs: Vec<_> = g.walk(o, d, 0.0, t1, Rgb::ONE).collect();
        assert!(segs.len() >= 4, "{segs:?}");
        assert_eq!(segs[0].t0, 0.0);
        assert_eq!(segs.last().unwrap().t1, t1);
        for w in segs.windows(2) {
            assert_eq!(w[0].t1, w[1].t0);
            assert!(w[0].t0 <= w[0].t1);
        }
        // Each segment's majorant is its cell's: x rises along the ray.
        for s in &segs {
            let mid = o + d * (0.5 * (s.t0 + s.t1));
            let cell = (mid.x * 4.0).floor().clamp(0.0, 3.0);
            assert_eq!(s.sigma_maj.x, cell + 1.0, "{s:?}");
        }
        // Axis-parallel rays, either sign of zero.
        let segs: Vec<_> = g
            .walk(
                Vec3A::new(0.9, 0.5, 0.5),
                Vec3A::new(-1.0, -0.0, 0.0),
                0.0,
                0.9,
                Rgb::ONE,
            )
            .collect();
        assert_eq!(segs.len(), 4);
    }
}
