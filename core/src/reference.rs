//! The conventions of the reference images rayfarm is measured against, where they depart
//! from the scene files beside them: what to change in a parsed description so that it
//! renders what the reference shows. Used by the image tests and the benchmarks alike, so
//! that one finding lives in one place. It must not touch anything a user's render sees.

use crate::SceneDescription;
use crate::description::{ConductorSpec, MaterialDesc, MicrofacetKind, Rgb};

/// What Tungsten rendered for veach-mis, where the pbrt-v4 conversion departs from it.
/// Each was located by comparing regions of the image (plates, wall, floor, lights):
///
/// - Its scene.json gives the four copper plates `"albedo": 0.3`, which the conversion
///   drops: as written, the plates reflect 3.3× what the reference shows. Tungsten
///   multiplies its full conductor Fresnel by the albedo, so the plates get
///   [`ConductorSpec::ScaledEtaK`] with 0.3. pbrt's `reflectance` form with 0.3·F0 (what
///   this test used before) is not the same model: its Fresnel rises to 1, and loses its
///   colour, at grazing angles, and the camera sees the lower plates at 68°–83° from their
///   normals (50°, 68°, 79°, 83° from top to bottom). Measured on the rows of each plate
///   at `maxdepth 3`: +15%, +49%, +92%, +106% (red) with that form, +1%, +4%, +15%, +21%
///   with the scaled one; the rest is indirect light, which the reference lacks (below).
/// - Tungsten's plates are Beckmann, not pbrt's Trowbridge–Reitz, and its roughness is α
///   as written (like `remaproughness false`).
/// - The reference holds direct lighting only: rendered with `maxdepth 1` every cell of a
///   16 × 9 grid over the image matches it to 0.1%, while the file's `maxdepth 3` adds
///   +2% (near the lights) to +40% (far from them) on the diffuse wall and floor.
///
/// Tungsten's masking term is the separable Smith G1·G1 where ours is height-correlated;
/// here one of the two directions is always near enough the normal for Λ = 0, and the
/// measured match leaves no room for it to matter.
pub fn tungsten_veach_mis(desc: &mut SceneDescription) {
    desc.integrator.max_depth = 1;
    for m in &mut desc.materials {
        if let MaterialDesc::Conductor { spec, roughness } = m {
            roughness.distribution = MicrofacetKind::Beckmann;
            if let ConductorSpec::EtaK { eta, k } = *spec {
                *spec = ConductorSpec::ScaledEtaK {
                    eta,
                    k,
                    scale: Rgb::splat(0.3),
                };
            }
        }
    }
}

/// What Tungsten rendered for veach-bidir, where the pbrt-v4 conversion departs from it.
/// Located, as for veach-mis, by comparing bands of the image (by the reference's
/// brightness: the ceiling lit directly by the floor lamp, down to the corners lit only
/// indirectly) at 256×256, 1024 spp, `path`:
///
/// - Tungsten's scene.json gives the lamps' `rough_conductor` (VN) `"distribution":
///   "beckmann"`, roughness 0.25 as α; the conversion keeps α (`remaproughness false`)
///   but pbrt-v4 has only Trowbridge–Reitz. Beckmann alone brightens the image by 1.2%,
///   the directly lit ceiling as much as the rest.
/// - The reference holds two bounces fewer than the file's `maxdepth 7`: Tungsten's
///   `max_bounces` N allows N − 1 scattering events (its path tracer samples lights only
///   while `bounce < maxBounces − 1`; its BDPT keeps s + t ≤ N + 1 vertices), and the
///   conversion writes N + 1 (cornell-box's 65 is Tungsten's default 64 plus one;
///   veach-mis's 3 renders what its direct-only reference shows at 1). Mean bias per
///   channel (R/G/B) against the reference:
///   as written (TR, 7) +1.43/+0.95/+0.56%, growing from −0.7% on the ceiling to +4% and
///   +10% where the light is only indirect; TR at 6 +0.45/+0.21/+0.02% (ceiling −0.9%,
///   dim parts +2%); Beckmann at 6 +1.6/+1.3/+1.1%; Beckmann at 5 −0.05/−0.02/+0.02%,
///   every brightness band within 0.6% but the darkest (+1.1%, caustics and fireflies).
///   Seed to seed (128×128, 512 spp) the global bias moves by ±0.2%.
pub fn tungsten_veach_bidir(desc: &mut SceneDescription) {
    desc.integrator.max_depth = 5;
    for m in &mut desc.materials {
        if let MaterialDesc::Conductor { roughness, .. } = m {
            roughness.distribution = MicrofacetKind::Beckmann;
        }
    }
}
