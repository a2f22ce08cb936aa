//! The four Bitterli scenes (skipped with a note when ../shared is absent).

use super::*;
use crate::description::{IntegratorKind, PhotonDesc};

// --- The Bitterli scenes -------------------------------------------------------------

#[test]
fn cornell_box_loads() {
    let Some(path) = bitterli("cornell-box") else {
        return;
    };
    let p = load(&path).unwrap();
    let d = &p.description;
    assert_eq!(d.shapes.len(), 8);
    assert_eq!(d.materials.len(), 8);
    assert!(d.lights.is_empty());
    assert_eq!(
        d.shapes.iter().filter(|s| s.area_light.is_some()).count(),
        1
    );
    let light = d.shapes.iter().find_map(|s| s.area_light.clone()).unwrap();
    assert_eq!(light.radiance, Vec3::new(17.0, 12.0, 4.0));
    assert!(!light.two_sided);
    assert_eq!((d.film.width, d.film.height), (1024, 1024));
    assert_eq!(d.sampler.kind, SamplerKind::Sobol);
    assert_eq!(d.sampler.samples_per_pixel, 64);
    assert_eq!(d.filter.kind, FilterKind::Triangle);
    assert_eq!(d.filter.radius, [1.0, 1.0]);
    assert_eq!(d.integrator.max_depth, 65);
    assert_eq!(d.integrator.requested, None);
    assert_eq!(d.camera.fov_deg, 19.5);
    // The camera sits at world (0, 1, 6.8).
    let eye = d
        .camera
        .camera_from_world
        .inverse()
        .transform_point3(Vec3::ZERO);
    assert!(eye.abs_diff_eq(Vec3::new(0.0, 1.0, 6.8), 1e-5), "{eye}");
    // Every shape is an inline mesh asset; all are listed once.
    assert_eq!(d.assets.len(), 8);
    assert_eq!(p.assets.ids().count(), 8);
    assert_eq!(mesh(&p, 0).triangle_count(), 2);
    assert_eq!(mesh(&p, 5).triangle_count(), 12);
    assert_eq!(mesh(&p, 0).normals.len(), 4);
    assert_eq!(mesh(&p, 0).uvs.len(), 4);
    assert!(p.warnings.is_empty(), "{:?}", p.warnings);
}

#[test]
fn veach_mis_loads() {
    let Some(path) = bitterli("veach-mis") else {
        return;
    };
    let p = load(&path).unwrap();
    let d = &p.description;
    assert_eq!(d.shapes.len(), 9);
    assert_eq!(d.materials.len(), 6);
    assert_eq!((d.film.width, d.film.height), (1280, 720));
    assert_eq!(d.sampler.samples_per_pixel, 1);
    let spheres: Vec<f32> = d
        .shapes
        .iter()
        .filter_map(|s| match s.kind {
            ShapeKind::Sphere { radius } => Some(radius),
            _ => None,
        })
        .collect();
    assert_eq!(spheres, vec![1.0, 0.5, 0.05]);
    assert_eq!(
        d.shapes.iter().filter(|s| s.area_light.is_some()).count(),
        3
    );
    let smooth = &d.materials[1];
    let MaterialDesc::Conductor {
        spec: ConductorSpec::EtaK { eta, k },
        roughness,
    } = smooth
    else {
        panic!("{smooth:?}");
    };
    assert_eq!(*eta, Vec3::new(0.200438, 0.924033, 1.102212));
    assert_eq!(*k, Vec3::new(3.912949, 2.452848, 2.142188));
    assert_eq!(
        (roughness.u, roughness.v, roughness.remap),
        (0.01.into(), 0.01.into(), false)
    );
    // The sphere of radius 1 sits at (0, 6.5, -2.8).
    let i = d
        .shapes
        .iter()
        .position(|s| s.kind == ShapeKind::Sphere { radius: 1.0 })
        .unwrap();
    assert!(origin_of(&p, i).abs_diff_eq(Vec3::new(0.0, 6.5, -2.8), 1e-6));
    assert!(p.warnings.is_empty(), "{:?}", p.warnings);
}

#[test]
fn water_caustic_loads_with_its_binary_ply_and_sppm_parameters() {
    let Some(path) = bitterli("water-caustic") else {
        return;
    };
    let p = load(&path).unwrap();
    let d = &p.description;
    assert_eq!(d.shapes.len(), 10);
    assert_eq!(d.materials.len(), 9);
    assert_eq!(d.sampler.kind, SamplerKind::Independent);
    assert_eq!(d.sampler.samples_per_pixel, 32);
    assert_eq!(d.integrator.requested, None);
    assert_eq!(
        d.integrator.kind,
        IntegratorKind::Sppm(PhotonDesc {
            radius: 0.01,
            photons_per_pass: None
        })
    );
    assert_eq!(d.integrator.max_depth, 9);
    assert!(p.warnings.is_empty(), "{:?}", p.warnings);
    let water = mesh(&p, 8);
    assert_eq!(water.triangle_count(), 102_938);
    assert_eq!(water.positions.len(), 63_768);
    assert_eq!(water.normals.len(), 63_768);
    assert_eq!(water.uvs.len(), 63_768);
    assert_eq!(mesh(&p, 9).triangle_count(), 513);
    assert_eq!(mesh(&p, 9).normals.len(), 0);
    assert!(
        matches!(d.materials[d.shapes[8].material as usize], MaterialDesc::Dielectric { eta, .. } if eta == 1.8)
    );
    // Transform [1 0 0 0  0 1.5 0 0 ...] scales y by 1.5.
    let y = d.shapes[8].world_from_object.transform_vector3(Vec3::Y);
    assert_eq!(y, Vec3::new(0.0, 1.5, 0.0));
}

#[test]
fn veach_bidir_loads_with_bdpt_substitution() {
    let Some(path) = bitterli("veach-bidir") else {
        return;
    };
    let p = load(&path).unwrap();
    let d = &p.description;
    assert_eq!(d.shapes.len(), 14);
    // Four named materials; the emitters inherit "Diffuse" from outside their attributes.
    assert_eq!(d.materials.len(), 4);
    assert_eq!(
        d.shapes.iter().filter(|s| s.area_light.is_some()).count(),
        2
    );
    assert_eq!(d.integrator.requested.as_deref(), Some("bdpt"));
    assert_eq!(d.integrator.max_depth, 7);
    assert!(
        has_warning(&p, "Integrator \"bdpt\" substituted by \"path\""),
        "{:?}",
        p.warnings
    );
    // Its lamps sit behind glass: the warning names the integrators that render that.
    assert!(
        has_warning(&p, "`--integrator causticpath` or `sppm`"),
        "{:?}",
        p.warnings
    );
    assert_eq!(p.warnings.len(), 1, "{:?}", p.warnings);
    assert_eq!(d.sampler.kind, SamplerKind::Independent);
    assert_eq!(d.camera.fov_deg, 35.0);
    // Mesh001.ply is used once; every referenced asset is listed once.
    let mut ids = d.assets.clone();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), d.assets.len());
    assert!(d.assets.iter().all(|id| p.assets.contains(id)));
}
