//! Piecewise-constant distributions over [0, 1] and [0, 1]², for importance sampling an
//! environment map by its texels.
//!
//! Owns sampling and density of tabulated functions; it must not know what the function
//! is (texel brightness, power).

use glam::Vec2;

/// A piecewise-constant density over [0, 1] in proportion to `func`'s `n` values (their
/// absolute values; uniform if they are all zero).
#[derive(Clone, Debug)]
pub struct Distribution1D {
    func: Vec<f32>,
    /// `n + 1` cumulative values from 0 to 1.
    cdf: Vec<f32>,
    /// Integral of `func` over [0, 1] (its mean).
    integral: f32,
}

impl Distribution1D {
    /// The distribution of `func` (at least one value).
    pub fn new(func: &[f32]) -> Self {
        let n = func.len().max(1);
        let func: Vec<f32> = if func.is_empty() {
            vec![0.0]
        } else {
            func.iter().map(|v| v.abs()).collect()
        };
        let mut cdf = Vec::with_capacity(n + 1);
        cdf.push(0.0f64);
        let mut acc = 0.0f64;
        for &f in &func {
            acc += f as f64 / n as f64;
            cdf.push(acc);
        }
        let integral = acc;
        let cdf = if integral > 0.0 {
            cdf.iter().map(|&c| (c / integral) as f32).collect()
        } else {
            (0..=n).map(|i| i as f32 / n as f32).collect()
        };
        Self {
            func,
            cdf,
            integral: integral as f32,
        }
    }

    /// Number of pieces.
    pub fn len(&self) -> usize {
        self.func.len()
    }

    /// Whether it has no pieces (never: [`Distribution1D::new`] keeps at least one).
    pub fn is_empty(&self) -> bool {
        self.func.is_empty()
    }

    /// Integral of the function over [0, 1].
    pub fn integral(&self) -> f32 {
        self.integral
    }

    /// Density of piece `i` (0 where the function is, or where it is zero everywhere).
    pub fn density(&self, i: usize) -> f32 {
        if self.integral > 0.0 {
            self.func[i] / self.integral
        } else {
            0.0
        }
    }

    /// Samples `u` in [0, 1): (x in [0, 1], density, piece).
    pub fn sample(&self, u: f32) -> (f32, f32, usize) {
        let n = self.func.len();
        // The last piece whose start is at or below u, skipping empty pieces at the end.
        let o = (self.cdf.partition_point(|&c| c <= u).max(1) - 1).min(n - 1);
        let width = self.cdf[o + 1] - self.cdf[o];
        let mut du = u - self.cdf[o];
        if width > 0.0 {
            du /= width;
        }
        let x = ((o as f32 + du.clamp(0.0, 1.0)) / n as f32).min(1.0);
        (x, self.density(o), o)
    }

    /// The piece holding `x` in [0, 1].
    pub fn piece(&self, x: f32) -> usize {
        let n = self.func.len();
        ((x * n as f32) as isize).clamp(0, n as isize - 1) as usize
    }
}

/// A piecewise-constant density over [0, 1]² of a `width × height` table (row-major,
/// row `y` at v ∈ [y/h, (y+1)/h]): a marginal over rows, a conditional within each.
#[derive(Clone, Debug)]
pub struct Distribution2D {
    conditional: Vec<Distribution1D>,
    marginal: Distribution1D,
}

impl Distribution2D {
    /// The distribution of `func` (`width × height` values, at least one).
    pub fn new(func: &[f32], width: usize, height: usize) -> Self {
        debug_assert_eq!(func.len(), width * height);
        let conditional: Vec<Distribution1D> =
            func.chunks(width.max(1)).map(Distribution1D::new).collect();
        let rows: Vec<f32> = conditional.iter().map(|c| c.integral()).collect();
        Self {
            marginal: Distribution1D::new(&rows),
            conditional,
        }
    }

    /// Samples a point of [0, 1]² from `u`: the point and its density.
    pub fn sample(&self, u: Vec2) -> (Vec2, f32) {
        let (v, pdf_v, row) = self.marginal.sample(u.y);
        let (x, pdf_u, _) = self.conditional[row].sample(u.x);
        (Vec2::new(x, v), pdf_u * pdf_v)
    }

    /// Density at `p` in [0, 1]².
    pub fn pdf(&self, p: Vec2) -> f32 {
        let row = self.marginal.piece(p.y);
        let c = &self.conditional[row];
        let integral = self.marginal.integral();
        if integral > 0.0 {
            c.func[c.piece(p.x)] / integral
        } else {
            0.0
        }
    }

    /// Bytes it holds (memory estimates).
    pub fn bytes(&self) -> usize {
        let per = |d: &Distribution1D| (d.func.len() + d.cdf.len()) * 4;
        self.conditional.iter().map(per).sum::<usize>() + per(&self.marginal)
    }
}

/// A piecewise-constant function over [0, 1]² (`width × height` values, row-major) that
/// is sampled within a window, a rectangle of [0, 1]² given with each sample: a summed-area
/// table gives its integral over any rectangle exactly, and each coordinate is inverted
/// in turn (x by the window's marginal, y within the column x fell in).
#[derive(Clone, Debug)]
pub struct Windowed2D {
    func: Vec<f32>,
    /// `sum[y][x]` = Σ of `func` over columns `0..=x`, rows `0..=y` (f64: no drift).
    sum: Vec<f64>,
    width: usize,
    height: usize,
}

/// A rectangle of [0, 1]²: its low and high corners.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Window {
    /// Low corner.
    pub lo: Vec2,
    /// High corner.
    pub hi: Vec2,
}

impl Window {
    /// The rectangle with corners `a` and `b` (in any order).
    pub fn new(a: Vec2, b: Vec2) -> Self {
        Self {
            lo: a.min(b),
            hi: a.max(b),
        }
    }

    /// Whether `p` lies in it (edges included).
    pub fn contains(&self, p: Vec2) -> bool {
        p.cmpge(self.lo).all() && p.cmple(self.hi).all()
    }
}

impl Windowed2D {
    /// The function of `func` (absolute values).
    pub fn new(func: &[f32], width: usize, height: usize) -> Self {
        debug_assert_eq!(func.len(), width * height);
        let func: Vec<f32> = func.iter().map(|v| v.abs()).collect();
        let mut sum = vec![0.0f64; width * height];
        for y in 0..height {
            let mut row = 0.0f64;
            for x in 0..width {
                row += func[y * width + x] as f64;
                sum[y * width + x] = row + if y > 0 { sum[(y - 1) * width + x] } else { 0.0 };
            }
        }
        Self {
            func,
            sum,
            width,
            height,
        }
    }

    /// The table at integer corner `(x, y)` (0 on the low edges).
    fn corner(&self, x: usize, y: usize) -> f64 {
        if x == 0 || y == 0 {
            return 0.0;
        }
        let (x, y) = ((x - 1).min(self.width - 1), (y - 1).min(self.height - 1));
        self.sum[y * self.width + x]
    }

    /// ∫ over [0, x] × [0, y]: the table interpolated bilinearly, which is exact for a
    /// piecewise-constant function.
    fn cumulative(&self, x: f32, y: f32) -> f64 {
        let x = (x.clamp(0.0, 1.0) * self.width as f32) as f64;
        let y = (y.clamp(0.0, 1.0) * self.height as f32) as f64;
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (dx, dy) = (x - x0 as f64, y - y0 as f64);
        let v00 = self.corner(x0, y0);
        let v10 = self.corner(x0 + 1, y0);
        let v01 = self.corner(x0, y0 + 1);
        let v11 = self.corner(x0 + 1, y0 + 1);
        (1.0 - dx) * (1.0 - dy) * v00
            + dx * (1.0 - dy) * v10
            + (1.0 - dx) * dy * v01
            + dx * dy * v11
    }

    /// ∫ of the function over `w` (the domain's measure: [0, 1]² has area 1).
    pub fn integral(&self, w: &Window) -> f64 {
        let s = self.cumulative(w.hi.x, w.hi.y) - self.cumulative(w.lo.x, w.hi.y)
            + self.cumulative(w.lo.x, w.lo.y)
            - self.cumulative(w.hi.x, w.lo.y);
        (s / (self.width * self.height) as f64).max(0.0)
    }

    /// The value at `p`.
    pub fn eval(&self, p: Vec2) -> f32 {
        let x = ((p.x * self.width as f32) as usize).min(self.width - 1);
        let y = ((p.y * self.height as f32) as usize).min(self.height - 1);
        self.func[y * self.width + x]
    }

    /// Density at `p` of samples within `w` (0 outside it or where it holds nothing).
    pub fn pdf(&self, p: Vec2, w: &Window) -> f32 {
        let total = self.integral(w);
        if total <= 0.0 || !w.contains(p) {
            return 0.0;
        }
        (self.eval(p) as f64 / total) as f32
    }

    /// Samples a point of `w` from `u`: the point and its density, or `None` where the
    /// function is zero over the whole window.
    pub fn sample(&self, u: Vec2, w: &Window) -> Option<(Vec2, f32)> {
        let total = self.integral(w);
        if total <= 0.0 {
            return None;
        }
        let x = invert(
            |x| self.integral(&Window::new(w.lo, Vec2::new(x, w.hi.y))) / total,
            u.x,
            w.lo.x,
            w.hi.x,
            self.width,
        );
        // Within the column x fell in, y by the window's rows.
        let n = self.width as f32;
        let mut column = Window::new(
            Vec2::new((x * n).floor() / n, w.lo.y),
            Vec2::new((x * n).ceil() / n, w.hi.y),
        );
        if column.lo.x == column.hi.x {
            column.hi.x += 1.0 / n;
        }
        let in_column = self.integral(&column);
        if in_column <= 0.0 {
            return None;
        }
        let y = invert(
            |y| self.integral(&Window::new(column.lo, Vec2::new(column.hi.x, y))) / in_column,
            u.y,
            w.lo.y,
            w.hi.y,
            self.height,
        );
        let p = Vec2::new(x, y);
        Some((p, (self.eval(p) as f64 / total) as f32))
    }
}

/// The `t` in `[lo, hi]` where the monotone, piecewise-linear cumulative `c` (knots at
/// multiples of `1 / n`) reaches `u`: the knot interval by bisection, then a linear solve.
fn invert(c: impl Fn(f32) -> f64, u: f32, lo: f32, hi: f32, n: usize) -> f32 {
    let u = u as f64;
    let nf = n as f32;
    // Knots inside (lo, hi), as integers k with lo < k / n < hi.
    let (mut a, mut b) = ((lo * nf).floor() as i64, (hi * nf).ceil() as i64);
    let knot = |k: i64| ((k as f32) / nf).clamp(lo, hi);
    while b - a > 1 {
        let m = (a + b) / 2;
        if c(knot(m)) <= u {
            a = m;
        } else {
            b = m;
        }
    }
    let (t0, t1) = (knot(a), knot(b));
    let (c0, c1) = (c(t0), c(t1));
    if c1 > c0 {
        (t0 + ((u - c0) / (c1 - c0)).clamp(0.0, 1.0) as f32 * (t1 - t0)).clamp(lo, hi)
    } else {
        t0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_dimension_samples_in_proportion_and_reports_its_density() {
        let d = Distribution1D::new(&[1.0, 0.0, 3.0]);
        assert!((d.integral() - 4.0 / 3.0).abs() < 1e-6);
        let (x, pdf, o) = d.sample(0.5);
        assert_eq!(o, 2, "u = 0.5 lies in the last piece (cdf 0.25, 0.25, 1)");
        assert!((pdf - 3.0 / (4.0 / 3.0)).abs() < 1e-5);
        assert!((x - (2.0 + 1.0 / 3.0) / 3.0).abs() < 1e-5, "{x}");
        let (_, _, o) = d.sample(0.1);
        assert_eq!(o, 0);
        assert_eq!(d.density(1), 0.0);
        // All zero: uniform positions, density 0 (nothing to sample for).
        let z = Distribution1D::new(&[0.0, 0.0]);
        assert_eq!(z.sample(0.75).0, 0.75);
        assert_eq!(z.sample(0.75).1, 0.0);
    }

    #[test]
    fn two_dimensions_density_integrates_to_one_and_matches_samples() {
        let f = [1.0, 2.0, 0.0, 4.0, 0.5, 0.5];
        let d = Distribution2D::new(&f, 3, 2);
        // ∫ pdf over the six cells (each 1/6 of the square) is 1.
        let mut total = 0.0;
        for y in 0..2 {
            for x in 0..3 {
                total += d.pdf(Vec2::new((x as f32 + 0.5) / 3.0, (y as f32 + 0.5) / 2.0)) / 6.0;
            }
        }
        assert!((total - 1.0).abs() < 1e-5, "{total}");
        for i in 0..64 {
            let u = Vec2::new((i % 8) as f32 / 8.0 + 0.06, (i / 8) as f32 / 8.0 + 0.06);
            let (p, pdf) = d.sample(u);
            assert!((pdf - d.pdf(p)).abs() < 1e-4 * pdf.max(1.0), "{p} {pdf}");
            assert!(pdf > 0.0, "a sample never lands on a zero cell");
        }
    }

    #[test]
    fn a_window_integrates_exactly_and_samples_inside_it_by_the_function() {
        let f = [1.0, 2.0, 0.0, 4.0, 0.5, 0.5, 3.0, 1.0, 2.0];
        let d = Windowed2D::new(&f, 3, 3);
        let all = Window::new(Vec2::ZERO, Vec2::ONE);
        assert!((d.integral(&all) - 14.0 / 9.0).abs() < 1e-9);
        // Half of the centre cell (0.5) and all of the one to its right (0.5): (0.25 + 0.5) / 9.
        let w = Window::new(Vec2::new(0.5, 1.0 / 3.0), Vec2::new(1.0, 2.0 / 3.0));
        assert!(
            (d.integral(&w) - 0.75 / 9.0).abs() < 1e-7,
            "{}",
            d.integral(&w)
        );
        // Stratified samples: all inside, density as pdf() says, and a histogram by cell
        // in proportion to the function over the window.
        let w = Window::new(Vec2::new(0.2, 0.1), Vec2::new(0.9, 0.8));
        let m = 64;
        let mut hits = [0u32; 9];
        for i in 0..m * m {
            let u = Vec2::new(
                ((i % m) as f32 + 0.5) / m as f32,
                ((i / m) as f32 + 0.5) / m as f32,
            );
            let (p, pdf) = d.sample(u, &w).unwrap();
            assert!(w.contains(p), "{p}");
            assert!(
                (pdf - d.pdf(p, &w)).abs() < 1e-4 * pdf,
                "{p}: {pdf} vs {}",
                d.pdf(p, &w)
            );
            hits[(p.y * 3.0) as usize * 3 + (p.x * 3.0) as usize] += 1;
        }
        let total = d.integral(&w);
        for (c, &h) in hits.iter().enumerate() {
            let (cx, cy) = ((c % 3) as f32 / 3.0, (c / 3) as f32 / 3.0);
            let cell = Window::new(
                Vec2::new(cx, cy).max(w.lo),
                Vec2::new(cx + 1.0 / 3.0, cy + 1.0 / 3.0).min(w.hi),
            );
            let share = if cell.lo.cmplt(cell.hi).all() {
                d.integral(&cell) / total
            } else {
                0.0
            };
            let got = h as f64 / (m * m) as f64;
            assert!((got - share).abs() < 0.01, "cell {c}: {got} vs {share}");
        }
        assert!(
            d.sample(
                Vec2::splat(0.5),
                &Window::new(Vec2::new(2.0 / 3.0, 0.0), Vec2::new(1.0, 1.0 / 3.0))
            )
            .is_none(),
            "a zero cell alone"
        );
    }
}
