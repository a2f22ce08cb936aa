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
