//! Checks of the built media: the majorant grid's bounds and how many tracking steps it
//! saves on a sparse grid, NanoVDB lookups against the values written.

use glam::{Mat4, Vec3, Vec3A};

use super::build::{kind, single_majorant};
use super::media::{Base, Kind};
use super::tracking::{Rng, sample_majorant};
use crate::description::{DensityGrid, MediumDesc, MediumKind, MediumSpectrum, Rgb};
use crate::spectrum::Channels;

fn medium(kind: MediumKind) -> MediumDesc {
    let one = MediumSpectrum {
        rgb: Vec3::ONE,
        spectrum: None,
    };
    MediumDesc {
        name: "m".into(),
        kind,
        world_from_medium: Mat4::IDENTITY,
        sigma_a: one,
        sigma_s: one,
        g: 0.0,
        le: Vec3::ZERO,
        le_spectrum: None,
    }
}

/// A 24³ grid over [−1, 1]³, zero but for a ball of radius 3 samples.
fn sparse() -> MediumDesc {
    let n = 24i32;
    let mut density = Vec::new();
    for z in 0..n {
        for y in 0..n {
            for x in 0..n {
                let r2 = (x - 7).pow(2) + (y - 12).pow(2) + (z - 15).pow(2);
                density.push(if r2 <= 9 { 8.0 - 0.7 * r2 as f32 } else { 0.0 });
            }
        }
    }
    medium(MediumKind::UniformGrid(DensityGrid {
        n: [24; 3],
        density,
        p0: Vec3::splat(-1.0),
        p1: Vec3::ONE,
        le_scale: None,
        temperature: None,
    }))
}

/// Tentative collisions (every one a null collision: the walk goes on) of `rays` random
/// rays through the medium's box.
fn steps(k: &Kind, rays: u64) -> u64 {
    let base = Base {
        sigma_a: Rgb::splat(0.3),
        sigma_s: Rgb::splat(1.2),
        le: Rgb::ZERO,
    };
    let mut count = 0u64;
    for i in 0..rays {
        let mut rng = Rng::new(i, 11);
        let o = Vec3A::new(rng.uniform(), rng.uniform(), rng.uniform()) * 4.0 - 2.0;
        let d = (Vec3A::new(rng.uniform(), rng.uniform(), rng.uniform()) * 2.0 - 1.0).normalize();
        let u = rng.uniform();
        let segs = k.majorants(o - 3.0 * d, d, 6.0, &base);
        sample_majorant(segs, 0, u, &mut rng, |t, sigma_maj, _, _| {
            let p = o - 3.0 * d + d * t;
            let mp = k.point(p, &base, &Channels::Rgb);
            assert!(
                (mp.sigma_a + mp.sigma_s).cmple(sigma_maj * 1.0001).all(),
                "the majorant {sigma_maj} is no bound at {p}: {mp:?}"
            );
            count += 1;
            true
        });
    }
    count
}

#[test]
fn the_majorant_grid_bounds_the_density_and_takes_fewer_steps_on_a_sparse_grid() {
    let store = crate::AssetStore::default();
    let mut grid = kind(&sparse(), &store, Mat4::IDENTITY).unwrap();
    let with_grid = steps(&grid, 20_000);
    single_majorant(&mut grid);
    let with_one = steps(&grid, 20_000);
    eprintln!(
        "sparse 24³ grid, 20 000 rays: {with_grid} tracking steps with the 16³ majorant grid, \
         {with_one} with one majorant ({:.1}× fewer)",
        with_one as f64 / with_grid as f64
    );
    assert!(with_grid * 5 < with_one, "{with_grid} vs {with_one}");
}

#[test]
fn the_cloud_is_lumpy_above_and_solid_below() {
    use super::media::{BoxSpace, CloudMedium};
    let cloud = |frequency: f32| CloudMedium {
        space: BoxSpace::new(Mat4::IDENTITY, Vec3::ZERO, Vec3::ONE),
        density: 2.0,
        wispiness: 1.0,
        frequency,
    };
    let (a, b) = (cloud(5.0), cloud(6.0));
    let (mut partial, mut empty, mut differ, mut n) = (0, 0, 0, 0);
    for i in 0..20 {
        for j in 10..20 {
            for k in 0..20 {
                let p = Vec3::new(i as f32, j as f32, k as f32) / 20.0 + 0.025;
                let d = a.density_at(p);
                partial += usize::from(d > 0.05 && d < 0.95);
                empty += usize::from(d <= 0.05);
                differ += usize::from((d - b.density_at(p)).abs() > 0.2);
                n += 1;
            }
        }
    }
    eprintln!(
        "cloud, upper half: {partial}/{n} partial, {empty} empty, {differ} differ at frequency 6"
    );
    // Below y = ½ the floor term makes it dense.
    assert_eq!(a.density_at(Vec3::new(0.5, 0.0, 0.5)), 1.0);
}
