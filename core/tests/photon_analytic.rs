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
        spectra: Vec::new(),
        media: Vec::new(),
        camera_medium: None,
        camera: CameraDesc {
            camera_from_world: Mat4::IDENTITY,
            fov_deg: 60.0,
            lens_radius: 0.0,
            focal_distance: 1e6,
            screen_window: None,
            projection: Default::default(),
        },
        film: FilmDesc {
            width: 16,
            height: 16,
            filename: "test.exr".into(),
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
                spectrum: None,
                power: None,
                image: None,
                radiance: Vec3::splat(0.5),
                two_sided: false,
            }),
            reverse_orientation: true,
            alpha: None,
            medium_interface: None,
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
    let caustic = IntegratorKind::CausticPath(CausticDesc {
        radius: Some(0.3),
        photons_per_pass: Some(2000),
    });
    for kind in [
        IntegratorKind::Sppm(photons(0.3, 2000)),
        IntegratorKind::PhotonMap(photons(0.3, 2000)),
        caustic,
    ] {
        let desc = furnace_with_glass(kind, 4);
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

/// The furnace with a glass ball (radius 0.4, η 1.5) filling the view: L = 1 still, and
/// most light reaching the walls in view comes through the glass, so a caustic estimate
/// counted twice (photons and the paths that hit the emitter through the ball) or not at
/// all moves the image far from 1.
fn furnace_with_glass(kind: IntegratorKind, spp: u32) -> SceneDescription {
    let mut desc = furnace(kind, spp);
    desc.materials.push(MaterialDesc::Dielectric {
        dispersion: None,
        eta: 1.5,
        roughness: Roughness {
            u: 0.0.into(),
            v: 0.0.into(),
            remap: false,
            distribution: Default::default(),
        },
    });
    desc.shapes.push(ShapeDesc {
        kind: ShapeKind::Sphere { radius: 0.4 },
        world_from_object: Mat4::from_translation(Vec3::new(0.0, 0.0, 0.5)),
        material: 1,
        area_light: None,
        reverse_orientation: false,
        alpha: None,
        medium_interface: None,
    });
    desc
}

#[test]
fn caustic_paths_render_the_furnace_through_glass_at_one() {
    let caustic = IntegratorKind::CausticPath(CausticDesc {
        radius: Some(0.1),
        photons_per_pass: Some(20_000),
    });
    let desc = furnace_with_glass(caustic, 16);
    let film = render(&desc, &Bucket::tiled(16, 16, 8, SampleRange::all(16)));
    let m = mean(&film);
    // The same scene with the caustic map emptied: what the photons carry.
    let scene = Scene::build(&desc, &AssetStore::default()).unwrap();
    let setup = scene.photon_setup().unwrap();
    let (photons, stats) = shoot_pass(&scene, 0, 20_000, 2);
    let maps = PassMaps::build(&setup, 0, &photons);
    let caustic_map = maps.caustic.as_ref().expect("a caustic map");
    eprintln!(
        "furnace through glass: mean {m:?}; pass 0 stored {} of {} photons, all caustic",
        stats.stored, stats.emitted
    );
    assert!(photons.iter().all(|p| p.is_caustic() && !p.is_direct()));
    assert!(maps.global.is_empty());
    assert_eq!(caustic_map.len(), photons.len());
    assert!(
        stats.stored > 1000,
        "photons reach the walls through the ball"
    );
    let empty = PassMaps::build(&setup, 0, &[]);
    let block = rayfarm_core::render::render_bucket_photons(
        &scene,
        &Bucket {
            rect: Rect::full(16, 16),
            samples: SampleRange { start: 0, end: 1 },
        },
        &empty,
    )
    .unwrap()
    .0;
    let mut without = Film::new(16, 16);
    without.merge(&block).unwrap();
    let w = mean(&without);
    eprintln!("  without photons: {w:?}");
    // Measured 1.0071 (1.0032 at 128 spp, as the radius shrinks); without the photons
    // 0.8235: they carry 18% of the image.
    for c in m {
        assert!((c - 1.0).abs() < 0.02, "{m:?}");
    }
    for c in w {
        assert!(c < 0.85, "the photons carry a large share: {w:?}");
    }
}

#[test]
fn caustic_paths_bound_the_whole_path_by_maxdepth_as_path_tracing_does() {
    // Seen through the ball, a wall is the third scattering event; at maxdepth 4 a photon
    // of two bounces (in and out of the ball) would make a path of five, which path
    // tracing never counts, and neither may the caustic map.
    let caustic = IntegratorKind::CausticPath(CausticDesc {
        radius: Some(0.1),
        photons_per_pass: Some(20_000),
    });
    let mut desc = furnace_with_glass(caustic, 32);
    desc.integrator.max_depth = 4;
    let buckets = Bucket::tiled(16, 16, 8, SampleRange::all(32));
    let c = mean(&render(&desc, &buckets));
    desc.integrator.kind = IntegratorKind::Path;
    let p = mean(&render(&desc, &buckets));
    eprintln!("furnace through glass, maxdepth 4: causticpath {c:?}, path {p:?}");
    // Measured 0.6738 against 0.6729; counting every photon instead gave 0.8033.
    for (c, p) in c.iter().zip(p) {
        assert!(
            (c / p - 1.0).abs() < 0.01,
            "causticpath {c} against path {p}"
        );
        assert!(p < 0.9, "maxdepth cuts the furnace short: {p}");
    }
}

#[test]
fn causticpath_without_glass_or_mirrors_is_path_tracing_with_no_passes() {
    let caustic = IntegratorKind::CausticPath(CausticDesc {
        radius: None,
        photons_per_pass: None,
    });
    let desc = furnace(caustic, 4);
    let scene = Scene::build(&desc, &AssetStore::default()).unwrap();
    assert_eq!(scene.photon_setup(), None, "nothing to aim photons at");
    let buckets = Bucket::tiled(16, 16, 8, SampleRange::all(4));
    let mut path = desc.clone();
    path.integrator.kind = IntegratorKind::Path;
    assert_eq!(render(&desc, &buckets).rgb(), render(&path, &buckets).rgb());
    // With the ball, it has passes.
    let glass = Scene::build(&furnace_with_glass(caustic, 4), &AssetStore::default()).unwrap();
    assert_eq!(glass.photon_setup().map(|s| s.passes(4)), Some(4));
}
