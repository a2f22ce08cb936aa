//! Photon mapping on scenes whose image is known, and the determinism distribution rests
//! on: a photon is a pure function of (photon index, pass, seed), so any cut of a pass's
//! index range, and any cut of the image into buckets, gives the same film bit for bit.

use glam::{Mat4, Vec3};
use rayfarm_core::description::*;
use rayfarm_core::photon::{PassMaps, shoot, shoot_pass};
use rayfarm_core::render::render_film;
use rayfarm_core::{AssetStore, Bucket, Film, Rect, SampleRange, Scene};

/// Inside a unit sphere of albedo 0.5 emitting 0.5 (pbrt-v4's furnace): L = 1 everywhere.
fn furnace(kind: IntegratorKind, spp: u32) -> SceneDescription {
    SceneDescription {
        camera: CameraDesc {
            camera_from_world: Mat4::IDENTITY,
            fov_deg: 60.0,
            lens_radius: 0.0,
            focal_distance: 1e6,
            screen_window: None,
        },
        film: FilmDesc {
            width: 16,
            height: 16,
            filename: "test.exr".into(),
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
            kind,
            max_depth: 100,
            rr_depth: IntegratorDesc::DEFAULT_RR_DEPTH,
            max_component_value: None,
            requested: None,
        },
        textures: vec![],
        materials: vec![MaterialDesc::Diffuse {
            reflectance: RgbTexture::Constant(Vec3::splat(0.5)),
        }],
        shapes: vec![ShapeDesc {
            kind: ShapeKind::Sphere { radius: 1.0 },
            world_from_object: Mat4::IDENTITY,
            material: 0,
            area_light: Some(AreaLightDesc {
                radiance: Vec3::splat(0.5),
                two_sided: false,
            }),
            reverse_orientation: true,
        }],
        lights: vec![],
        assets: vec![],
    }
}

fn photons(radius: f32, n: u32) -> PhotonDesc {
    PhotonDesc {
        radius,
        photons_per_pass: Some(n),
    }
}

fn render(desc: &SceneDescription, buckets: &[Bucket]) -> Film {
    let scene = Scene::build(desc, &AssetStore::default()).expect("builds");
    render_film(&scene, buckets, 2, &|_| {})
}

fn mean(film: &Film) -> [f64; 3] {
    film.mean_rgb()
}

#[test]
fn progressive_photon_mapping_renders_the_furnace_at_one() {
    let desc = furnace(IntegratorKind::Sppm(photons(0.2, 20_000)), 8);
    let film = render(&desc, &Bucket::tiled(16, 16, 8, SampleRange::all(8)));
    let m = mean(&film);
    eprintln!("furnace mean {m:?}");
    // Measured 0.9982: photons carry all but the emission and the direct light.
    for c in m {
        assert!((c - 1.0).abs() < 0.03, "{m:?}");
    }
}

#[test]
fn final_gather_photon_mapping_renders_the_furnace_at_one() {
    let desc = furnace(IntegratorKind::PhotonMap(photons(0.2, 50_000)), 8);
    let film = render(&desc, &Bucket::tiled(16, 16, 8, SampleRange::all(8)));
    let m = mean(&film);
    eprintln!("furnace mean {m:?}");
    // Measured 0.9947: the global map, read by one gather ray, carries the indirect light.
    for c in m {
        assert!((c - 1.0).abs() < 0.03, "{m:?}");
    }
}

#[test]
fn a_photon_is_a_pure_function_of_index_pass_and_seed() {
    let desc = furnace(IntegratorKind::Sppm(photons(0.2, 3000)), 4);
    let scene = Scene::build(&desc, &AssetStore::default()).unwrap();
    let mut whole = Vec::new();
    shoot(&scene, 2, 0..3000, &mut whole);
    assert!(whole.len() > 3000, "photons bounce: {}", whole.len());
    // Any cut of the index range, shot in any order, concatenated by range start.
    let mut parts = Vec::new();
    for r in [2000..3000, 0..17, 17..2000] {
        let mut out = Vec::new();
        shoot(&scene, 2, r.clone(), &mut out);
        parts.push((r.start, out));
    }
    parts.sort_by_key(|p| p.0);
    let cut: Vec<_> = parts.into_iter().flat_map(|p| p.1).collect();
    assert_eq!(cut, whole);
    let (threaded, stats) = shoot_pass(&scene, 2, 3000, 3);
    assert_eq!(threaded, whole);
    assert_eq!(stats.emitted, 3000);
    assert_eq!(stats.stored, whole.len() as u64);
    // Another pass or another seed shoots other photons.
    let mut other = Vec::new();
    shoot(&scene, 3, 0..3000, &mut other);
    assert_ne!(other[..100], whole[..100]);
    let mut seeded = desc.clone();
    seeded.sampler.seed = 1;
    let scene1 = Scene::build(&seeded, &AssetStore::default()).unwrap();
    let mut reseeded = Vec::new();
    shoot(&scene1, 2, 0..3000, &mut reseeded);
    assert_ne!(reseeded[..100], whole[..100]);
    // Maps from the same photons answer the same.
    let setup = scene.photon_setup().unwrap();
    let (a, b) = (
        PassMaps::build(&setup, 2, &whole),
        PassMaps::build(&setup, 2, &cut),
    );
    let q = glam::Vec3A::new(0.0, 0.0, 1.0);
    let (mut na, mut nb) = (Vec::new(), Vec::new());
    a.global.for_each_within(q, |p| na.push(p.power.to_array()));
    b.global.for_each_within(q, |p| nb.push(p.power.to_array()));
    assert!(!na.is_empty());
    assert_eq!(na, nb);
}

#[test]
fn photon_films_do_not_depend_on_how_the_image_is_cut() {
    for kind in [
        IntegratorKind::Sppm(photons(0.3, 2000)),
        IntegratorKind::PhotonMap(photons(0.3, 2000)),
    ] {
        let desc = furnace(kind, 4);
        let one = render(
            &desc,
            &[Bucket {
                rect: Rect::full(16, 16),
                samples: SampleRange::all(4),
            }],
        );
        let tiles = render(&desc, &Bucket::tiled(16, 16, 5, SampleRange::all(4)));
        let mut split = Vec::new();
        for s in SampleRange::all(4).split(3) {
            split.extend(Bucket::tiled(16, 16, 7, s));
        }
        split.reverse();
        let split = render(&desc, &split);
        // One bucket on one thread shoots its passes itself (render_bucket).
        let scene = Scene::build(&desc, &AssetStore::default()).unwrap();
        let block = rayfarm_core::render::render_bucket(
            &scene,
            &Bucket {
                rect: Rect::full(16, 16),
                samples: SampleRange::all(4),
            },
        );
        let mut alone = Film::new(16, 16);
        alone.merge(&block).unwrap();
        assert_eq!(one.rgb(), tiles.rgb(), "{kind:?}");
        assert_eq!(one.rgb(), split.rgb(), "{kind:?}");
        assert_eq!(one.rgb(), alone.rgb(), "{kind:?}");
    }
}
