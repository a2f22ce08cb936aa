//! Shared pieces of the hard-case tests: scene descriptions built in code, rendering a
//! description, and comparing two renders within their own noise.

#![allow(dead_code)]

use glam::{Mat4, Vec3};
use rayfarm_core::description::*;
use rayfarm_core::render::{RenderStats, render_film_with_stats};
use rayfarm_core::{AssetStore, Bucket, Film, SampleRange, Scene};

/// A description with a pinhole camera at the origin looking down +z (fov 40°), a box
/// filter of half a pixel (each sample lands in its own pixel with weight 1), Sobol
/// samples and the given contents.
pub(crate) fn scene(
    shapes: Vec<ShapeDesc>,
    materials: Vec<MaterialDesc>,
    lights: Vec<LightDesc>,
    size: u32,
    spp: u32,
) -> SceneDescription {
    SceneDescription {
        spectra: Vec::new(),
        media: Vec::new(),
        camera_medium: None,
        camera: CameraDesc {
            camera_from_world: Mat4::IDENTITY,
            fov_deg: 40.0,
            lens_radius: 0.0,
            focal_distance: 1e6,
            screen_window: None,
            projection: Default::default(),
        },
        film: FilmDesc {
            width: size,
            height: size,
            filename: "hard.exr".into(),
            sensor: Default::default(),
            crop: None,
        },
        sampler: SamplerDesc {
            kind: SamplerKind::Sobol,
            samples_per_pixel: spp,
            seed: 0,
        },
        filter: FilterDesc {
            kind: FilterKind::Box,
            radius: [0.5, 0.5],
        },
        integrator: IntegratorDesc {
            colour: rayfarm_core::description::ColourMode::Rgb,
            light_sampler: Default::default(),
            kind: IntegratorKind::Path,
            max_depth: 100,
            rr_depth: IntegratorDesc::DEFAULT_RR_DEPTH,
            max_component_value: None,
            requested: None,
        },
        textures: vec![],
        materials,
        shapes,
        lights,
        assets: vec![],
    }
}

/// A shape with no emission and normal orientation.
pub(crate) fn shape(kind: ShapeKind, world_from_object: Mat4, material: u32) -> ShapeDesc {
    ShapeDesc {
        kind,
        world_from_object,
        material,
        area_light: None,
        reverse_orientation: false,
        alpha: None,
        medium_interface: None,
    }
}

/// Lambertian with albedo `r`.
pub(crate) fn diffuse(r: f32) -> MaterialDesc {
    MaterialDesc::Diffuse {
        reflectance: RgbTexture::Constant(Vec3::splat(r)),
    }
}

/// Smooth dielectric of relative IOR `eta`.
pub(crate) fn glass(eta: f32) -> MaterialDesc {
    MaterialDesc::Dielectric {
        dispersion: None,
        eta,
        roughness: Roughness {
            u: 0.0.into(),
            v: 0.0.into(),
            remap: true,
            distribution: MicrofacetKind::TrowbridgeReitz,
        },
    }
}

/// The axis-aligned box `[lo, hi]` as 12 outward-wound triangles, added to `assets`.
pub(crate) fn box_mesh(lo: Vec3, hi: Vec3, assets: &mut AssetStore) -> ShapeKind {
    let c = |i: usize| {
        Vec3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        )
    };
    let positions = (0..8).map(c).collect();
    #[rustfmt::skip]
    let indices = vec![
        0, 2, 3, 0, 3, 1, // −z
        4, 5, 7, 4, 7, 6, // +z
        0, 1, 5, 0, 5, 4, // −y
        2, 6, 7, 2, 7, 3, // +y
        0, 4, 6, 0, 6, 2, // −x
        1, 3, 7, 1, 7, 5, // +x
    ];
    let asset = assets.insert_mesh(&MeshData {
        positions,
        normals: vec![],
        uvs: vec![],
        indices,
    });
    ShapeKind::Mesh { asset }
}

/// Renders the whole film in 8×8 buckets on 2 threads.
pub(crate) fn render(desc: &SceneDescription, assets: &AssetStore) -> (Film, RenderStats) {
    let scene = Scene::build(desc, assets).expect("scene builds");
    let (w, h) = scene.resolution();
    let buckets: Vec<Bucket> = Bucket::tiled(w, h, 8, SampleRange::all(scene.spp()));
    render_film_with_stats(&scene, &buckets, 2, &|_| {})
}

/// Per-channel mean of two films' difference divided by its standard error (each
/// pixel's variance estimate summed): |z| ≲ 4 when both estimate the same image.
pub(crate) fn mean_difference_z(a: &Film, b: &Film) -> [f64; 3] {
    let mut out = [0.0; 3];
    for (c, o) in out.iter_mut().enumerate() {
        let (mut d, mut var) = (0.0, 0.0);
        for (p, q) in a.pixels().iter().zip(b.pixels()) {
            d += p.value()[c] - q.value()[c];
            var += p.variance()[c] + q.variance()[c];
        }
        *o = d / var.sqrt().max(1e-300);
    }
    out
}

/// Mean over pixels and channels of (a − b)² / (var a + var b): about 1 when both
/// estimate the same image (a χ² per degree of freedom), far more when they differ.
pub(crate) fn chi2_per_pixel(a: &Film, b: &Film) -> f64 {
    let (mut s, mut n) = (0.0, 0);
    for (p, q) in a.pixels().iter().zip(b.pixels()) {
        for c in 0..3 {
            let var = p.variance()[c] + q.variance()[c];
            let d = p.value()[c] - q.value()[c];
            if var > 0.0 {
                s += d * d / var;
                n += 1;
            } else if d != 0.0 {
                s += f64::INFINITY;
                n += 1;
            }
        }
    }
    s / n.max(1) as f64
}

/// Every resolved pixel value is finite.
pub(crate) fn all_finite(film: &Film) -> bool {
    film.pixels().iter().all(|p| {
        p.value().iter().all(|v| v.is_finite()) && p.variance().iter().all(|v| v.is_finite())
    })
}
