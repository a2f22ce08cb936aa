//! Participating media: the built form of the description's media (homogeneous, and
//! `uniformgrid` densities with one majorant, their largest, over their box), the interfaces that
//! shapes carry, the phase function ([`phase`]), distance sampling against a majorant
//! and transmittance ([`tracking`]) and `Integrator "volpath"` ([`volpath`]).
//!
//! Owns what a medium is at render time and which medium a ray is in after it leaves a
//! surface (pbrt-v4's rule: a shape with an interface decides by the side the ray leaves
//! to, one without leaves the ray in the medium it was in). A scene whose integrator
//! ignores media, or that has none a ray can be in, builds no [`SceneMedia`]: its paths
//! are the path tracer's ([`crate::integrator`]), unchanged. It must not parse.

use glam::{DMat4, Mat4, Vec3A};

use crate::description::{
    DensityGrid, IntegratorKind, LightSpectrum, MediumDesc, MediumInterfaceDesc, MediumKind, Rgb,
    SceneDescription,
};
use crate::light::Emission;
use crate::spectrum::Channels;

pub mod phase;
pub mod tracking;
pub mod volpath;

/// A coefficient in the lanes of a path: its RGB, or the file's spectrum times a scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Coefficient {
    /// RGB transport's value (spectral transport upsamples it when there is no spectrum).
    pub rgb: Rgb,
    /// Index into the scene's spectra and its scale, when the file gave a spectrum.
    pub spectrum: Option<LightSpectrum>,
}

impl Coefficient {
    /// In the lanes `ch`: RGB as given; spectra sampled, RGB as an unbounded spectrum.
    #[inline]
    pub fn at(&self, ch: &Channels) -> Rgb {
        match (ch, self.spectrum) {
            (Channels::Rgb, _) => self.rgb,
            (_, Some(s)) => ch.spectrum(s.spectrum, self.rgb) * s.scale,
            (_, None) => ch.unbounded(self.rgb),
        }
    }
}

/// A `uniformgrid` medium's density in render space.
#[derive(Clone, Debug)]
pub struct Grid {
    n: [u32; 3],
    density: Vec<f32>,
    /// The largest density: the majorant's factor (one bound for the whole box).
    max: f32,
    medium_from_render: Mat4,
    p0: Vec3A,
    p1: Vec3A,
}

impl Grid {
    fn new(g: &DensityGrid, medium_from_render: Mat4) -> Self {
        Self {
            n: g.n,
            max: g.density.iter().fold(0.0f32, |m, &d| m.max(d)),
            density: g.density.clone(),
            medium_from_render,
            p0: g.p0.into(),
            p1: g.p1.into(),
        }
    }

    /// The part of the ray `o + t·d` (`d` a unit render-space direction), `t` in
    /// [0, `length`), inside the box: (t0, t1), or `None`.
    pub fn clip(&self, o: Vec3A, d: Vec3A, length: f32) -> Option<(f32, f32)> {
        let om = self.medium_from_render.transform_point3a(o);
        let dm = self.medium_from_render.transform_vector3a(d);
        let (mut t0, mut t1) = (0.0f32, length);
        for a in 0..3 {
            let inv = 1.0 / dm[a];
            let (mut near, mut far) = ((self.p0[a] - om[a]) * inv, (self.p1[a] - om[a]) * inv);
            if near > far {
                std::mem::swap(&mut near, &mut far);
            }
            // A ray parallel to the slab and outside it gives NaN or ±inf: outside.
            if near.is_nan() || far.is_nan() {
                return None;
            }
            t0 = t0.max(near);
            t1 = t1.min(far);
        }
        (t0 < t1).then_some((t0, t1))
    }

    /// The density at render-space `p`: trilinear between the samples at cell centres,
    /// zero outside the box (pbrt-v4's `SampledGrid` lookup).
    pub fn at(&self, p: Vec3A) -> f32 {
        let pm = self.medium_from_render.transform_point3a(p);
        let u = (pm - self.p0) / (self.p1 - self.p0);
        let [nx, ny, nz] = self.n.map(|v| v as i64);
        let s = [
            u.x * nx as f32 - 0.5,
            u.y * ny as f32 - 0.5,
            u.z * nz as f32 - 0.5,
        ];
        let i = s.map(|v| v.floor());
        let f = [s[0] - i[0], s[1] - i[1], s[2] - i[2]];
        let i = i.map(|v| v as i64);
        let sample = |x: i64, y: i64, z: i64| {
            if x < 0 || y < 0 || z < 0 || x >= nx || y >= ny || z >= nz {
                0.0
            } else {
                self.density[((z * ny + y) * nx + x) as usize]
            }
        };
        let lerp = |t: f32, a: f32, b: f32| (1.0 - t) * a + t * b;
        let mut zs = [0.0f32; 2];
        for (dz, out) in zs.iter_mut().enumerate() {
            let z = i[2] + dz as i64;
            let y0 = lerp(f[0], sample(i[0], i[1], z), sample(i[0] + 1, i[1], z));
            let y1 = lerp(
                f[0],
                sample(i[0], i[1] + 1, z),
                sample(i[0] + 1, i[1] + 1, z),
            );
            *out = lerp(f[1], y0, y1);
        }
        lerp(f[2], zs[0], zs[1])
    }
}

/// One medium at render time: homogeneous, or its coefficients times a grid's density.
#[derive(Clone, Debug)]
pub struct Medium {
    /// Absorption per unit length.
    pub sigma_a: Coefficient,
    /// Scattering per unit length.
    pub sigma_s: Coefficient,
    /// Henyey–Greenstein asymmetry.
    pub g: f32,
    /// Emitted radiance, `None` where it is zero.
    pub le: Option<Emission>,
    /// `uniformgrid`'s density; `None` for a homogeneous medium.
    pub grid: Option<Grid>,
}

/// The coefficients of a medium in the lanes of one path, with its majorant.
#[derive(Clone, Copy, Debug)]
pub struct Coefficients {
    /// Absorption.
    pub sigma_a: Rgb,
    /// Scattering.
    pub sigma_s: Rgb,
    /// The majorant: an upper bound of the extinction (for a homogeneous medium, equal).
    pub sigma_maj: Rgb,
}

impl Medium {
    /// Its coefficients in the lanes `ch` (a grid's at density 1, with the majorant of
    /// its largest density).
    #[inline]
    pub fn coefficients(&self, ch: &Channels) -> Coefficients {
        let sigma_a = self.sigma_a.at(ch);
        let sigma_s = self.sigma_s.at(ch);
        let max = self.grid.as_ref().map_or(1.0, |g| g.max);
        Coefficients {
            sigma_a,
            sigma_s,
            sigma_maj: (sigma_a + sigma_s) * max,
        }
    }

    /// The part of the ray (unit direction) in [0, `length`) where the medium may be
    /// non-empty.
    #[inline]
    pub fn clip(&self, o: Vec3A, d: Vec3A, length: f32) -> Option<(f32, f32)> {
        match &self.grid {
            None => Some((0.0, length)),
            Some(g) => g.clip(o, d, length),
        }
    }

    /// The factor on the coefficients at `p` (1 for a homogeneous medium).
    #[inline]
    pub fn density(&self, p: Vec3A) -> f32 {
        self.grid.as_ref().map_or(1.0, |g| g.at(p))
    }
}

/// A scene's media, as `"volpath"` reads them.
#[derive(Clone, Debug)]
pub struct SceneMedia {
    /// The description's media, in order.
    pub media: Vec<Medium>,
    /// Each shape's interface (`None`: the shape does not change the medium).
    pub interfaces: Vec<Option<MediumInterfaceDesc>>,
    /// The medium camera rays start in.
    pub camera: Option<u32>,
}

impl SceneMedia {
    /// The media of `desc` when its integrator renders them and a ray can be in one;
    /// `emission` turns a medium's `Le` into the scene's [`Emission`] (its spectrum
    /// added to the scene's table for spectral transport). Warns, once, where the
    /// integrator ignores media that the scene has (as pbrt-v4 warns and ignores them).
    pub fn build(
        desc: &SceneDescription,
        render_from_world: DMat4,
        mut emission: impl FnMut(Rgb, Option<LightSpectrum>) -> Emission,
        warnings: &mut Vec<String>,
    ) -> Option<SceneMedia> {
        if desc.media.is_empty() {
            return None;
        }
        if desc.integrator.kind != IntegratorKind::VolPath {
            let name = desc
                .integrator
                .requested
                .as_deref()
                .unwrap_or(match desc.integrator.kind {
                    IntegratorKind::Path => "path",
                    IntegratorKind::Sppm(_) => "sppm",
                    IntegratorKind::PhotonMap(_) => "photonmap",
                    IntegratorKind::CausticPath(_) => "causticpath",
                    IntegratorKind::VolPath => "volpath",
                });
            warnings.push(format!(
                "the scene has participating media but integrator \"{name}\" ignores them \
                 (as pbrt-v4's does): use \"volpath\" to render them"
            ));
            return None;
        }
        let interfaces: Vec<_> = desc.shapes.iter().map(|s| s.medium_interface).collect();
        if desc.camera_medium.is_none() && interfaces.iter().all(Option::is_none) {
            return None;
        }
        let media = desc
            .media
            .iter()
            .map(|m| build_medium(m, render_from_world, &mut emission))
            .collect();
        Some(SceneMedia {
            media,
            interfaces,
            camera: desc.camera_medium,
        })
    }

    /// The medium a ray is in after leaving shape `shape`'s surface (geometric normal
    /// `n`) in direction `w`, having been in `current`.
    #[inline]
    pub fn after(&self, shape: u32, current: Option<u32>, n: Vec3A, w: Vec3A) -> Option<u32> {
        match self.interfaces[shape as usize] {
            Some(i) if w.dot(n) > 0.0 => i.outside,
            Some(i) => i.inside,
            None => current,
        }
    }
}

fn build_medium(
    m: &MediumDesc,
    render_from_world: DMat4,
    emission: &mut impl FnMut(Rgb, Option<LightSpectrum>) -> Emission,
) -> Medium {
    let grid = match &m.kind {
        MediumKind::Homogeneous => None,
        MediumKind::UniformGrid(g) => {
            let render_from_medium = render_from_world * m.world_from_medium.as_dmat4();
            Some(Grid::new(g, render_from_medium.inverse().as_mat4()))
        }
    };
    Medium {
        sigma_a: Coefficient {
            rgb: m.sigma_a.rgb,
            spectrum: m.sigma_a.spectrum,
        },
        sigma_s: Coefficient {
            rgb: m.sigma_s.rgb,
            spectrum: m.sigma_s.spectrum,
        },
        g: m.g,
        le: m.emits().then(|| emission(m.le, m.le_spectrum)),
        grid,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> Grid {
        // 2 × 1 × 1 over [0, 2] × [0, 1] × [0, 1]: sample centres at x = 0.5 and 1.5.
        let g = DensityGrid {
            n: [2, 1, 1],
            density: vec![1.0, 3.0],
            p0: glam::Vec3::ZERO,
            p1: glam::Vec3::new(2.0, 1.0, 1.0),
        };
        Grid::new(&g, Mat4::IDENTITY)
    }

    #[test]
    fn a_grid_is_trilinear_between_cell_centres_and_fades_to_zero_outside() {
        let g = grid();
        let at = |x: f32| g.at(Vec3A::new(x, 0.5, 0.5));
        assert_eq!(at(0.5), 1.0);
        assert_eq!(at(1.5), 3.0);
        assert_eq!(at(1.0), 2.0);
        // Half a cell from the boundary the neighbour outside (zero) weighs in.
        assert_eq!(at(1.75), 0.75 * 3.0);
        assert_eq!(g.at(Vec3A::new(0.5, 0.5, 0.75)), 0.75);
        assert_eq!(at(-1.0), 0.0);
    }

    #[test]
    fn rays_are_clipped_to_the_box() {
        let g = grid();
        let (t0, t1) = g
            .clip(Vec3A::new(-1.0, 0.5, 0.5), Vec3A::X, f32::INFINITY)
            .unwrap();
        assert!(
            (t0 - 1.0).abs() < 1e-6 && (t1 - 3.0).abs() < 1e-6,
            "{t0} {t1}"
        );
        assert_eq!(
            g.clip(Vec3A::new(-1.0, 0.5, 0.5), Vec3A::X, 0.5),
            None,
            "ends before the box"
        );
        assert_eq!(g.clip(Vec3A::new(-1.0, 2.0, 0.5), Vec3A::X, 10.0), None);
    }
}
