//! From a medium's description to its render-time form ([`super::media::Kind`]): grids
//! moved into [`SampledGrid`]s, RGB samples upsampled once, a NanoVDB asset decoded, and
//! each grid's majorant grid filled with the largest value its cells can take.
//!
//! Owns that translation only; what the values mean at a point is [`super::media`]'s. It
//! must not parse.

use glam::{Mat4, Vec3A};

use super::grid::{MajorantGrid, SampledGrid};
use super::media::{
    BoxSpace, CloudMedium, GridMedium, Kind, MAJORANT_RES, NANOVDB_MAJORANT_RES, NanoVdbMedium,
    RgbGridMedium, RgbSample,
};
use super::nanovdb::FloatGrid;
use crate::description::{MediumDesc, MediumKind};

/// Majorant cells per axis for a grid of `n` samples: pbrt-v4's 16, or fewer where the
/// grid has fewer samples (cells finer than the samples bound hardly tighter, and each
/// cell a ray crosses costs a segment).
fn majorant_res(n: [u32; 3]) -> [u32; 3] {
    n.map(|v| v.clamp(1, MAJORANT_RES))
}

/// The render-time form of `m`'s density, `medium_from_render` placing its box.
pub(super) fn kind(
    m: &MediumDesc,
    assets: &crate::AssetStore,
    medium_from_render: Mat4,
) -> Result<Kind, String> {
    Ok(match &m.kind {
        MediumKind::Homogeneous => Kind::Homogeneous,
        MediumKind::UniformGrid(g) => {
            let density = SampledGrid::new(g.n, g.density.clone());
            let majorant =
                MajorantGrid::new(majorant_res(g.n), |lo, hi| density.max_in(lo, hi, |v| *v));
            let le_scale = match &g.le_scale {
                Some(v) => SampledGrid::new(g.n, v.clone()),
                None => SampledGrid::new([1, 1, 1], vec![1.0]),
            };
            let temperature = g
                .temperature
                .as_ref()
                .map(|(v, t)| (SampledGrid::new(g.n, v.clone()), *t));
            Kind::Grid(Box::new(GridMedium {
                space: BoxSpace::new(medium_from_render, g.p0, g.p1),
                emissive: temperature.is_some() || m.emits(),
                density,
                le_scale,
                temperature,
                majorant,
            }))
        }
        MediumKind::RgbGrid(g) => {
            let grid = |v: &Option<Vec<[f32; 3]>>| {
                v.as_ref()
                    .map(|v| SampledGrid::new(g.n, v.iter().map(|&c| RgbSample::new(c)).collect()))
            };
            let (sigma_a, sigma_s, le) = (grid(&g.sigma_a), grid(&g.sigma_s), grid(&g.le));
            let majorant = RgbGridMedium::majorants(
                majorant_res(g.n),
                sigma_a.as_ref(),
                sigma_s.as_ref(),
                g.scale,
            );
            let illuminant = &crate::spectrum::ColorSpaceId::Srgb.get().illuminant;
            Kind::RgbGrid(Box::new(RgbGridMedium {
                space: BoxSpace::new(medium_from_render, g.p0, g.p1),
                sigma_a,
                sigma_s,
                le,
                scale: g.scale,
                le_scale: g.le_scale,
                illuminant,
                rgb_le_factor: crate::spectrum::photometric(|l| illuminant.eval(l)),
                majorant,
            }))
        }
        MediumKind::Cloud(c) => Kind::Cloud(Box::new(CloudMedium {
            space: BoxSpace::new(medium_from_render, c.p0, c.p1),
            density: c.density,
            wispiness: c.wispiness,
            frequency: c.frequency,
        })),
        MediumKind::NanoVdb(v) => {
            let bytes = assets
                .get(&v.asset)
                .ok_or_else(|| format!("NanoVDB file {:?} was not provided", v.file))?;
            let read =
                |name: &str| FloatGrid::read(bytes, name).map_err(|e| format!("{}: {e}", v.file));
            let density = read(&v.density_grid)?
                .ok_or_else(|| format!("{}: no grid named \"{}\"", v.file, v.density_grid))?;
            let temperature = read(&v.temperature_grid)?;
            let mut b = density.world_box;
            if let Some(t) = &temperature {
                b = [b[0].min(t.world_box[0]), b[1].max(t.world_box[1])];
            }
            let extent = Vec3A::from(b[1] - b[0]);
            let origin = Vec3A::from(b[0]);
            let majorant = MajorantGrid::new([NANOVDB_MAJORANT_RES; 3], |lo, hi| {
                density.max_in_world(origin + lo * extent, origin + hi * extent)
            });
            Kind::NanoVdb(Box::new(NanoVdbMedium {
                space: BoxSpace::new(medium_from_render, b[0], b[1]),
                density,
                temperature,
                le_scale: v.le_scale,
                kelvin: v.temperature,
                majorant,
            }))
        }
    })
}

/// The same medium with its majorant grid replaced by one cell, its largest: the
/// image must not change (only the number of tracking steps), which tests check.
pub(super) fn single_majorant(kind: &mut Kind) {
    let one = |g: &mut MajorantGrid| *g = MajorantGrid::single(g.max());
    match kind {
        Kind::Grid(g) => one(&mut g.majorant),
        Kind::RgbGrid(g) => one(&mut g.majorant),
        Kind::NanoVdb(v) => one(&mut v.majorant),
        Kind::Homogeneous | Kind::Cloud(_) => {}
    }
}

/// Refuses a description's grids that do not fill their grid, values that are not
/// finite and non-negative, and parameters that are not finite (what a submitted
/// description could hold that the parser would have refused).
pub fn check_kind(kind: &MediumKind) -> Result<(), String> {
    let count = |n: &[u32; 3]| n.iter().map(|&v| u64::from(v)).product::<u64>();
    let finite = |v: &[f32]| v.iter().all(|x| x.is_finite() && *x >= 0.0);
    let fits = |what: &str, n: &[u32; 3], len: usize| {
        if n.contains(&0) || count(n) > crate::bounds::MAX_GRID_VALUES || len as u64 != count(n) {
            Err(format!("{what}: {len} values for a grid of {n:?}"))
        } else {
            Ok(())
        }
    };
    match kind {
        MediumKind::Homogeneous => {}
        MediumKind::UniformGrid(g) => {
            if let Some(v) = &g.le_scale {
                fits("Lescale", &g.n, v.len())?;
                if !finite(v) {
                    return Err("Lescale values must be finite and non-negative".into());
                }
            }
            if let Some((v, t)) = &g.temperature {
                fits("temperature", &g.n, v.len())?;
                if !(finite(v) && t.offset.is_finite() && t.scale.is_finite()) {
                    return Err("temperature values must be finite and non-negative".into());
                }
            }
        }
        MediumKind::RgbGrid(g) => {
            for (what, v) in [
                ("sigma_a", &g.sigma_a),
                ("sigma_s", &g.sigma_s),
                ("Le", &g.le),
            ] {
                if let Some(v) = v {
                    fits(what, &g.n, v.len())?;
                    if !finite(v.as_flattened()) {
                        return Err(format!("{what} values must be finite and non-negative"));
                    }
                }
            }
            if g.sigma_a.is_none() && g.sigma_s.is_none() {
                return Err("an rgbgrid without sigma_a and sigma_s".into());
            }
            if !(finite(&[g.scale, g.le_scale])
                && g.p0.is_finite()
                && g.p1.is_finite()
                && g.p0.cmplt(g.p1).all())
            {
                return Err("rgbgrid scale, Lescale or box not finite".into());
            }
        }
        MediumKind::Cloud(c) => {
            if !([c.density, c.wispiness, c.frequency]
                .iter()
                .all(|v| v.is_finite())
                && c.p0.is_finite()
                && c.p1.is_finite()
                && c.p0.cmplt(c.p1).all())
            {
                return Err("cloud parameters or box not finite".into());
            }
        }
        MediumKind::NanoVdb(v) => {
            if !(finite(&[v.le_scale])
                && v.temperature.offset.is_finite()
                && v.temperature.scale.is_finite())
            {
                return Err("nanovdb Lescale or temperature parameters not finite".into());
            }
        }
    }
    Ok(())
}
