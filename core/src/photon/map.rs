//! The photon map: a hash grid over one pass's photons, for fixed-radius density estimation.
//!
//! Owns the nearest-neighbour structure. Cells are twice the search radius wide, so a
//! query visits at most 2×2×2 cells; cells hash into a table twice the photon count,
//! and a counting sort lays each slot's photons out contiguously, in photon-index order.
//! The grid is a pure function of (photons in index order, radius): every machine that
//! holds the same photons builds the same map and sums the same photons in the same order.
//! It must not shoot photons or know about pixels.

use glam::Vec3A;

use super::record::Photon;
use crate::description::Rgb;

/// A photon decoded for lookups.
#[derive(Clone, Copy, Debug)]
pub struct MapPhoton {
    /// Position.
    pub p: Vec3A,
    /// Power (already divided by nothing: [`PhotonMap::emitted`] normalises).
    pub power: Rgb,
    /// Unit direction back along the photon's path.
    pub wi: Vec3A,
    /// Scattering events between the light and here.
    pub bounces: u32,
}

/// Photons of one pass, gridded for fixed-radius queries.
#[derive(Clone, Debug)]
pub struct PhotonMap {
    /// Search radius; queries use exactly this radius.
    radius: f32,
    /// 1 / cell width (the cell is 2 × radius).
    inv_cell: f32,
    /// Table size − 1 (the size is a power of two).
    mask: u32,
    /// `starts[s]..starts[s + 1]` are the photons of slot `s`; `mask + 2` entries.
    starts: Vec<u32>,
    /// Photons grouped by slot, in photon-index order within a slot.
    photons: Vec<MapPhoton>,
    /// Photons emitted in the pass (stored or not): the density estimate's divisor.
    emitted: u64,
    /// Bounds of the photons grown by the radius: a query outside finds none, unhashed
    /// (a caustic map covers a corner of the scene, and is queried everywhere).
    lo: Vec3A,
    hi: Vec3A,
}

impl PhotonMap {
    /// Grids `photons` (in photon-index order) for queries of `radius`; `emitted` is the
    /// number of photons shot to produce them.
    pub fn build<'a>(
        photons: impl IntoIterator<Item = &'a Photon>,
        radius: f32,
        emitted: u64,
    ) -> Self {
        let decoded: Vec<MapPhoton> = photons
            .into_iter()
            .map(|p| MapPhoton {
                p: p.position(),
                power: p.power(),
                wi: p.wi(),
                bounces: p.bounces(),
            })
            .collect();
        let radius = if radius.is_finite() && radius > 0.0 {
            radius
        } else {
            1.0
        };
        let inv_cell = 0.5 / radius;
        let size = (2 * decoded.len()).max(1).next_power_of_two() as u32;
        let mask = size - 1;
        let slot_of = |p: Vec3A| slot(cell(p, inv_cell), mask);
        let mut starts = vec![0u32; size as usize + 1];
        for ph in &decoded {
            starts[slot_of(ph.p) as usize + 1] += 1;
        }
        for i in 1..starts.len() {
            starts[i] += starts[i - 1];
        }
        let mut fill = starts.clone();
        let mut placed = vec![
            MapPhoton {
                p: Vec3A::ZERO,
                power: Rgb::ZERO,
                wi: Vec3A::Z,
                bounces: 0,
            };
            decoded.len()
        ];
        for ph in decoded {
            let s = slot_of(ph.p) as usize;
            placed[fill[s] as usize] = ph;
            fill[s] += 1;
        }
        let (lo, hi) = placed.iter().fold(
            (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY)),
            |(lo, hi), ph| (lo.min(ph.p), hi.max(ph.p)),
        );
        Self {
            radius,
            inv_cell,
            mask,
            starts,
            photons: placed,
            emitted,
            lo: lo - Vec3A::splat(radius),
            hi: hi + Vec3A::splat(radius),
        }
    }

    /// The search radius.
    pub fn radius(&self) -> f32 {
        self.radius
    }

    /// Photons stored.
    pub fn len(&self) -> usize {
        self.photons.len()
    }

    /// Whether no photon is stored.
    pub fn is_empty(&self) -> bool {
        self.photons.is_empty()
    }

    /// Photons emitted in the pass.
    pub fn emitted(&self) -> u64 {
        self.emitted
    }

    /// Bytes the map takes in memory (grid and photons).
    pub fn memory_bytes(&self) -> usize {
        self.starts.len() * 4 + self.photons.len() * std::mem::size_of::<MapPhoton>()
    }

    /// Calls `f` for every photon strictly within the radius of `p`, in a fixed order.
    pub fn for_each_within(&self, p: Vec3A, mut f: impl FnMut(&MapPhoton)) {
        if p.cmplt(self.lo).any() || p.cmpgt(self.hi).any() {
            return;
        }
        let r2 = self.radius * self.radius;
        let lo = cell(p - Vec3A::splat(self.radius), self.inv_cell);
        let hi = cell(p + Vec3A::splat(self.radius), self.inv_cell);
        // Slots already visited: two cells may hash to one slot.
        let mut seen = [u32::MAX; 8];
        let mut n = 0;
        for z in lo[2]..=hi[2] {
            for y in lo[1]..=hi[1] {
                for x in lo[0]..=hi[0] {
                    let s = slot([x, y, z], self.mask);
                    if seen[..n].contains(&s) {
                        continue;
                    }
                    if n < seen.len() {
                        seen[n] = s;
                        n += 1;
                    }
                    let range = self.starts[s as usize]..self.starts[s as usize + 1];
                    for ph in &self.photons[range.start as usize..range.end as usize] {
                        if (ph.p - p).length_squared() < r2 {
                            f(ph);
                        }
                    }
                }
            }
        }
    }

    /// Σ weight(photon) · power over the photons within the radius, divided by the disk
    /// area and the photons emitted: the reflected radiance when `weight` is the BSDF
    /// along the photon's `wi` (zero for photons that must not count).
    pub fn estimate(&self, p: Vec3A, mut weight: impl FnMut(&MapPhoton) -> Rgb) -> Rgb {
        let mut sum = Rgb::ZERO;
        self.for_each_within(p, |ph| sum += weight(ph) * ph.power);
        if sum == Rgb::ZERO {
            return sum;
        }
        sum / (std::f32::consts::PI * self.radius * self.radius * self.emitted.max(1) as f32)
    }
}

/// Integer cell of `p`, cells `1 / inv_cell` wide (clamped far from overflow).
fn cell(p: Vec3A, inv_cell: f32) -> [i32; 3] {
    let c = (p * inv_cell)
        .floor()
        .clamp(Vec3A::splat(-1e9), Vec3A::splat(1e9));
    [c.x as i32, c.y as i32, c.z as i32]
}

/// Table slot of a cell (Teschner et al.'s spatial hash, mixed).
fn slot(c: [i32; 3], mask: u32) -> u32 {
    let h = (c[0] as u32).wrapping_mul(73_856_093)
        ^ (c[1] as u32).wrapping_mul(19_349_663)
        ^ (c[2] as u32).wrapping_mul(83_492_791);
    (crate::sampler::mix64(h as u64) as u32) & mask
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    fn cloud(n: usize, seed: u64) -> Vec<Photon> {
        (0..n)
            .map(|i| {
                let h = crate::sampler::mix64(seed ^ i as u64);
                let f = |k: u32| ((h >> (k * 16)) & 0xffff) as f32 / 65536.0;
                Photon::new(
                    Vec3A::new(f(0), f(1), f(2) * 0.1) * 2.0 - Vec3A::ONE,
                    Vec3::splat(1.0 + i as f32),
                    Vec3A::Z,
                    false,
                    1,
                )
            })
            .collect()
    }

    #[test]
    fn lookups_find_exactly_the_photons_brute_force_finds() {
        let photons = cloud(5000, 3);
        for radius in [0.01f32, 0.05, 0.3, 5.0] {
            let map = PhotonMap::build(&photons, radius, 5000);
            for q in 0..200u64 {
                let h = crate::sampler::mix64(q);
                let p = Vec3A::new(
                    (h & 0xffff) as f32 / 32768.0 - 1.0,
                    ((h >> 16) & 0xffff) as f32 / 32768.0 - 1.0,
                    // Inside the cloud's bounds, and above them by more than some radii.
                    if q % 2 == 0 { -0.9 } else { 0.5 },
                );
                let mut found: Vec<u32> = Vec::new();
                map.for_each_within(p, |ph| found.push(ph.power.x as u32));
                let mut brute: Vec<u32> = photons
                    .iter()
                    .filter(|ph| (ph.position() - p).length_squared() < radius * radius)
                    .map(|ph| ph.power().x as u32)
                    .collect();
                found.sort_unstable();
                brute.sort_unstable();
                assert_eq!(found, brute, "radius {radius} at {p}");
            }
        }
    }

    #[test]
    fn the_estimate_is_power_over_disk_area_and_emitted_count() {
        let ph = Photon::new(Vec3A::ZERO, Vec3::ONE, Vec3A::Z, false, 1);
        let map = PhotonMap::build(&[ph, ph], 0.5, 10);
        let e = map.estimate(Vec3A::new(0.1, 0.0, 0.0), |_| Rgb::splat(0.5));
        let expect = 2.0 * 0.5 / (std::f32::consts::PI * 0.25 * 10.0);
        assert!((e.x - expect).abs() < 1e-6, "{e} vs {expect}");
        assert_eq!(
            map.estimate(Vec3A::new(0.6, 0.0, 0.0), |_| Rgb::ONE),
            Rgb::ZERO
        );
        assert_eq!(
            PhotonMap::build(&[], 0.5, 10).estimate(Vec3A::ZERO, |_| Rgb::ONE),
            Rgb::ZERO
        );
    }
}
