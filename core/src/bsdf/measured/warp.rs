//! Piecewise-bilinear densities on [0, 1]², conditioned on parameters: the tables of a
//! measured BRDF and the warps that sample them (the structure pbrt-v4 calls
//! `PiecewiseLinear2D`, written here from its definition).
//!
//! A table holds, per slice of its parameters (a grid of parameter values, linearly
//! interpolated between), `ny` rows of `nx` values at the nodes of a regular grid over
//! [0, 1]², interpolated bilinearly. Built for sampling, each slice is normalised to
//! integrate to 1 and gets the running integrals along its rows (conditional) and of its
//! rows (marginal): [`Warp2D::sample`] inverts them, the linear pieces by the quadratic
//! formula, and [`Warp2D::invert`] maps a point back to the unit square it came from.
//! Interpolating between slices is linear in every stored quantity, so sampling and the
//! density stay consistent between parameter values.
//!
//! Owns the interpolation and the warps; what the tables mean is [`super`]'s. It must
//! not know about directions.

use glam::Vec2;

/// Largest f32 below 1.
const ONE_MINUS_EPSILON: f32 = 1.0 - f32::EPSILON / 2.0;

/// A table over [0, 1]², per slice of up to three parameters.
#[derive(Clone, Debug)]
pub(super) struct Warp2D {
    nx: usize,
    ny: usize,
    /// Values of each parameter axis.
    params: Vec<Vec<f32>>,
    /// Distance in slices between neighbouring values of each parameter (0 for a
    /// parameter with one value).
    strides: Vec<usize>,
    /// Per slice: normalised values (sampling tables) or the values as given.
    data: Vec<f32>,
    /// Factor from `data`'s bilinear interpolant to what [`Warp2D::eval`] returns.
    scale: f32,
    /// Per slice, `ny` running integrals of the rows (empty without sampling).
    marginal: Vec<f32>,
    /// Per slice and row, `nx` running integrals along the row.
    conditional: Vec<f32>,
}

/// A slice lookup: up to eight neighbouring slices and their weights.
struct Slices {
    index: [usize; 8],
    weight: [f32; 8],
    n: usize,
}

impl Slices {
    /// Interpolated value at `i` within a slice of `size` values of `table`.
    #[inline]
    fn at(&self, table: &[f32], size: usize, i: usize) -> f32 {
        let mut v = 0.0;
        for k in 0..self.n {
            v += self.weight[k] * table[self.index[k] * size + i];
        }
        v
    }
}

/// pbrt's interval search: the `i` in [0, n − 2] with `pred(i)` and not `pred(i + 1)`,
/// `pred` being true then false along the index.
#[inline]
fn find_interval(n: usize, pred: impl Fn(usize) -> bool) -> usize {
    let (mut lo, mut len) = (1usize, n.saturating_sub(2));
    while len > 0 {
        let half = len / 2;
        let mid = lo + half;
        if pred(mid) {
            lo = mid + 1;
            len -= half + 1;
        } else {
            len = half;
        }
    }
    (lo - 1).min(n.saturating_sub(2))
}

/// Solves for t in [0, 1] where a linear density from `a` to `b` integrates to `u`.
#[inline]
fn invert_linear(a: f32, b: f32, u: f32) -> f32 {
    if (a - b).abs() < 1e-4 * (a + b) {
        2.0 * u / (a + b)
    } else {
        (a - (a * a - 2.0 * u * (a - b)).max(0.0).sqrt()) / (a - b)
    }
}

impl Warp2D {
    /// A table of `slices × ny × nx` values `values` with parameter axes `params`
    /// (the first varying slowest); `sampling` normalises each slice and builds its
    /// integrals. The caller has checked the sizes (at least 2×2, every slice with mass
    /// when sampling).
    pub(super) fn new(
        values: &[f32],
        nx: usize,
        ny: usize,
        params: Vec<Vec<f32>>,
        sampling: bool,
    ) -> Self {
        let mut strides = vec![0; params.len()];
        let mut slices = 1;
        for (d, axis) in params.iter().enumerate().rev() {
            strides[d] = if axis.len() > 1 { slices } else { 0 };
            slices *= axis.len();
        }
        let n = nx * ny;
        debug_assert_eq!(values.len(), slices * n);
        let cells = ((nx - 1) * (ny - 1)) as f32;
        if !sampling {
            return Self {
                nx,
                ny,
                params,
                strides,
                data: values.to_vec(),
                scale: 1.0,
                marginal: Vec::new(),
                conditional: Vec::new(),
            };
        }
        let mut data = vec![0.0; slices * n];
        let mut marginal = vec![0.0; slices * ny];
        let mut conditional = vec![0.0; slices * n];
        for s in 0..slices {
            let v = &values[s * n..(s + 1) * n];
            let c = &mut conditional[s * n..(s + 1) * n];
            for y in 0..ny {
                let mut sum = 0.0f64;
                for x in 0..nx - 1 {
                    sum += 0.5 * (v[y * nx + x] as f64 + v[y * nx + x + 1] as f64);
                    c[y * nx + x + 1] = sum as f32;
                }
            }
            let m = &mut marginal[s * ny..(s + 1) * ny];
            let mut sum = 0.0f64;
            for y in 0..ny - 1 {
                sum += 0.5 * (c[y * nx + nx - 1] as f64 + c[(y + 1) * nx + nx - 1] as f64);
                m[y + 1] = sum as f32;
            }
            let norm = 1.0 / m[ny - 1];
            c.iter_mut().for_each(|x| *x *= norm);
            m.iter_mut().for_each(|x| *x *= norm);
            for (o, &x) in data[s * n..(s + 1) * n].iter_mut().zip(v) {
                *o = x * norm;
            }
        }
        Self {
            nx,
            ny,
            params,
            strides,
            data,
            scale: cells,
            marginal,
            conditional,
        }
    }

    /// The slices around parameter values `p` and their weights.
    fn slices(&self, p: &[f32]) -> Slices {
        let mut out = Slices {
            index: [0; 8],
            weight: [0.0; 8],
            n: 1,
        };
        out.weight[0] = 1.0;
        for (d, axis) in self.params.iter().enumerate() {
            if axis.len() == 1 {
                continue;
            }
            let i = find_interval(axis.len(), |k| axis[k] <= p[d]);
            let w1 = ((p[d] - axis[i]) / (axis[i + 1] - axis[i])).clamp(0.0, 1.0);
            let n = out.n;
            for k in 0..n {
                out.index[k + n] = out.index[k] + (i + 1) * self.strides[d];
                out.weight[k + n] = out.weight[k] * w1;
                out.index[k] += i * self.strides[d];
                out.weight[k] *= 1.0 - w1;
            }
            out.n = 2 * n;
        }
        out
    }

    /// The cell of `pos` (clamped to the grid) and the position within it.
    #[inline]
    fn cell(&self, pos: Vec2) -> (usize, usize, Vec2) {
        let p = pos * Vec2::new((self.nx - 1) as f32, (self.ny - 1) as f32);
        let x = (p.x.max(0.0) as usize).min(self.nx - 2);
        let y = (p.y.max(0.0) as usize).min(self.ny - 2);
        (x, y, p - Vec2::new(x as f32, y as f32))
    }

    /// The table's value at `pos` for parameters `p` (a density for a sampling table).
    pub(super) fn eval(&self, pos: Vec2, p: &[f32]) -> f32 {
        let s = self.slices(p);
        let (x, y, w) = self.cell(pos);
        let n = self.nx * self.ny;
        let i = y * self.nx + x;
        let at = |k: usize| s.at(&self.data, n, k);
        let (v00, v10, v01, v11) = (at(i), at(i + 1), at(i + self.nx), at(i + self.nx + 1));
        let a = (1.0 - w.x) * v00 + w.x * v10;
        let b = (1.0 - w.x) * v01 + w.x * v11;
        ((1.0 - w.y) * a + w.y * b) * self.scale
    }

    /// Warps the uniform `u` to the table's density for parameters `p`: the point and
    /// its density.
    pub(super) fn sample(&self, u: Vec2, p: &[f32]) -> (Vec2, f32) {
        let mut u = u.clamp(
            Vec2::splat(1.0 - ONE_MINUS_EPSILON),
            Vec2::splat(ONE_MINUS_EPSILON),
        );
        let s = self.slices(p);
        let (nx, ny, n) = (self.nx, self.ny, self.nx * self.ny);
        let marginal = |k: usize| s.at(&self.marginal, ny, k);
        let row = find_interval(ny, |k| marginal(k) < u.y);
        u.y -= marginal(row);
        let cond = |k: usize| s.at(&self.conditional, n, k);
        let r0 = cond(row * nx + nx - 1);
        let r1 = cond((row + 1) * nx + nx - 1);
        let ty = invert_linear(r0, r1, u.y);
        u.x *= (1.0 - ty) * r0 + ty * r1;
        let along = |k: usize| (1.0 - ty) * cond(row * nx + k) + ty * cond((row + 1) * nx + k);
        let col = find_interval(nx, |k| along(k) < u.x);
        u.x -= along(col);
        let i = row * nx + col;
        let at = |k: usize| s.at(&self.data, n, k);
        let c0 = (1.0 - ty) * at(i) + ty * at(i + nx);
        let c1 = (1.0 - ty) * at(i + 1) + ty * at(i + nx + 1);
        let tx = invert_linear(c0, c1, u.x);
        let pos = Vec2::new(
            (col as f32 + tx) / (nx - 1) as f32,
            (row as f32 + ty) / (ny - 1) as f32,
        );
        (pos, ((1.0 - tx) * c0 + tx * c1) * self.scale)
    }

    /// The inverse of [`Warp2D::sample`]: the uniform point that warps to `pos`, and
    /// the density at `pos`.
    pub(super) fn invert(&self, pos: Vec2, p: &[f32]) -> (Vec2, f32) {
        let s = self.slices(p);
        let (nx, ny, n) = (self.nx, self.ny, self.nx * self.ny);
        let (x, y, w) = self.cell(pos);
        let i = y * nx + x;
        let at = |k: usize| s.at(&self.data, n, k);
        let c0 = (1.0 - w.y) * at(i) + w.y * at(i + nx);
        let c1 = (1.0 - w.y) * at(i + 1) + w.y * at(i + nx + 1);
        let pdf = (1.0 - w.x) * c0 + w.x * c1;
        let cond = |k: usize| s.at(&self.conditional, n, k);
        let mut ux = w.x * (c0 + 0.5 * w.x * (c1 - c0));
        ux += (1.0 - w.y) * cond(i) + w.y * cond(i + nx);
        let r0 = cond(y * nx + nx - 1);
        let r1 = cond((y + 1) * nx + nx - 1);
        ux /= (1.0 - w.y) * r0 + w.y * r1;
        let mut uy = w.y * (r0 + 0.5 * w.y * (r1 - r0));
        uy += s.at(&self.marginal, ny, y);
        (Vec2::new(ux, uy), pdf * self.scale)
    }
}
