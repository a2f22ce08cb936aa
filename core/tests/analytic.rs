//! Analytic scenes whose images are known exactly (pbrt-v4's integrator tests), and the
//! partition invariance that distribution rests on.

use glam::{Mat4, Vec3};
use rayfarm_core::description::*;
use rayfarm_core::render::{render_bucket, render_film, render_film_with_stats};
use rayfarm_core::{AssetStore, Bucket, Film, Rect, SampleRange, Scene};

fn base(
    shapes: Vec<ShapeDesc>,
    materials: Vec<MaterialDesc>,
    lights: Vec<LightDesc>,
    spp: u32,
) -> SceneDescription {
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
            kind: FilterKind::Gaussian { sigma: 0.5 },
            radius: [1.5, 1.5],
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

fn unit_sphere(area_light: Option<AreaLightDesc>) -> ShapeDesc {
    ShapeDesc {
        kind: ShapeKind::Sphere { radius: 1.0 },
        world_from_object: Mat4::IDENTITY,
        material: 0,
        area_light,
        // Normals point inwards, towards the camera at the centre.
        reverse_orientation: true,
        alpha: None,
        medium_interface: None,
    }
}

fn diffuse(r: f32) -> MaterialDesc {
    MaterialDesc::Diffuse {
        reflectance: RgbTexture::Constant(Vec3::splat(r)),
    }
}

fn render_all(desc: &SceneDescription) -> Film {
    let scene = Scene::build(desc, &AssetStore::default()).expect("builds");
    let (w, h) = scene.resolution();
    let buckets: Vec<Bucket> = Bucket::tiled(w, h, 8, SampleRange::all(scene.spp()));
    render_film(&scene, &buckets, 2, &|_| {})
}

#[test]
fn furnace_emissive_diffuse_sphere_averages_one() {
    // Le = 0.5, albedo 0.5: L = Le / (1 − ρ) = 1 everywhere inside.
    let light = AreaLightDesc {
        spectrum: None,
        power: None,
        image: None,
        radiance: Vec3::splat(0.5),
        two_sided: false,
    };
    let desc = base(
        vec![unit_sphere(Some(light))],
        vec![diffuse(0.5)],
        vec![],
        64,
    );
    let film = render_all(&desc);
    let mean = film.mean_rgb();
    for c in mean {
        assert!((c - 1.0).abs() < 0.02, "mean {mean:?}");
    }
    assert_eq!(film.bad_samples(), 0);
}

#[test]
fn russian_roulette_from_any_depth_keeps_the_furnace_at_one_and_shortens_paths() {
    // Roulette changes variance only: wherever it starts, the image still averages 1, and
    // the earlier it starts the fewer rays the same samples trace.
    let light = AreaLightDesc {
        spectrum: None,
        power: None,
        image: None,
        radiance: Vec3::splat(0.5),
        two_sided: false,
    };
    let mut rays = Vec::new();
    for rr_depth in [1, 2, 5, 100] {
        let mut desc = base(
            vec![unit_sphere(Some(light.clone()))],
            vec![diffuse(0.5)],
            vec![],
            64,
        );
        desc.integrator.rr_depth = rr_depth;
        let scene = Scene::build(&desc, &AssetStore::default()).expect("builds");
        let buckets = [Bucket {
            rect: Rect::full(16, 16),
            samples: SampleRange::all(64),
        }];
        let (film, stats) = render_film_with_stats(&scene, &buckets, 1, &|_| {});
        let mean = film.mean_rgb();
        for c in mean {
            assert!((c - 1.0).abs() < 0.02, "rr_depth {rr_depth}: mean {mean:?}");
        }
        rays.push(stats.rays);
    }
    assert!(rays.windows(2).all(|w| w[0] < w[1]), "rays {rays:?}");
}

#[test]
fn furnace_point_light_of_intensity_pi_in_diffuse_sphere_averages_one() {
    // E = π / r² on the wall; L = ρ E / π + ρ L  ⇒  L = 0.5 / (1 − 0.5) = 1.
    let desc = base(
        vec![unit_sphere(None)],
        vec![diffuse(0.5)],
        vec![LightDesc::Point {
            spectrum: None,
            position: Vec3::ZERO,
            intensity: Vec3::splat(std::f32::consts::PI),
        }],
        64,
    );
    let mean = render_all(&desc).mean_rgb();
    for c in mean {
        assert!((c - 1.0).abs() < 0.02, "mean {mean:?}");
    }
}

fn two_spheres_scene() -> SceneDescription {
    let mut desc = base(
        vec![
            ShapeDesc {
                kind: ShapeKind::Sphere { radius: 0.5 },
                world_from_object: Mat4::from_translation(Vec3::new(0.2, -0.1, 3.0)),
                material: 1,
                area_light: None,
                reverse_orientation: false,
                alpha: None,
                medium_interface: None,
            },
            ShapeDesc {
                kind: ShapeKind::Sphere { radius: 0.3 },
                world_from_object: Mat4::from_translation(Vec3::new(-0.6, 0.5, 2.5)),
                material: 0,
                area_light: Some(AreaLightDesc {
                    spectrum: None,
                    power: None,
                    image: None,
                    radiance: Vec3::new(4.0, 3.0, 2.0),
                    two_sided: false,
                }),
                reverse_orientation: false,
                alpha: None,
                medium_interface: None,
            },
            ShapeDesc {
                kind: ShapeKind::Disk {
                    height: 0.0,
                    radius: 5.0,
                    inner_radius: 0.0,
                },
                world_from_object: Mat4::from_translation(Vec3::new(0.0, 0.0, 4.0)),
                material: 0,
                area_light: None,
                reverse_orientation: true,
                alpha: None,
                medium_interface: None,
            },
        ],
        vec![
            diffuse(0.7),
            MaterialDesc::Conductor {
                spec: ConductorSpec::EtaK {
                    eta: Vec3::new(0.2, 0.9, 1.1),
                    k: Vec3::new(3.9, 2.4, 2.1),
                },
                roughness: Roughness {
                    u: 0.2.into(),
                    v: 0.2.into(),
                    remap: false,
                    distribution: Default::default(),
                },
            },
        ],
        vec![LightDesc::Infinite {
            spectrum: None,
            radiance: Vec3::splat(0.2),
        }],
        12,
    );
    desc.film.width = 21;
    desc.film.height = 13;
    desc.integrator.max_depth = 5;
    desc
}

#[test]
fn partition_into_buckets_and_sample_ranges_gives_bit_identical_films() {
    let desc = two_spheres_scene();
    let scene = Scene::build(&desc, &AssetStore::default()).unwrap();
    let (w, h) = scene.resolution();
    let full = Rect::full(w, h);
    let all = SampleRange::all(scene.spp());

    let mut one = Film::new(w, h);
    one.merge(&render_bucket(
        &scene,
        &Bucket {
            rect: full,
            samples: all,
        },
    ))
    .unwrap();

    let tiles = full.grid(7, 5);
    let mut grid = Film::new(w, h);
    for rect in &tiles {
        grid.merge(&render_bucket(
            &scene,
            &Bucket {
                rect: *rect,
                samples: all,
            },
        ))
        .unwrap();
    }

    let mut split: Vec<Bucket> = tiles
        .iter()
        .flat_map(|rect| {
            all.split(3).into_iter().map(move |samples| Bucket {
                rect: *rect,
                samples,
            })
        })
        .collect();
    split.reverse();
    let threaded = render_film(&scene, &split, 2, &|_| {});

    assert!(one.samples() == (w * h * scene.spp()) as u64);
    assert!(one.mean_rgb()[0] > 0.01, "the scene must not be black");
    let strip = |f: &Film| {
        f.pixels()
            .iter()
            .map(|p| (p.rgb, p.rgb_sq, p.weight, p.samples))
            .collect::<Vec<_>>()
    };
    assert!(
        strip(&one) == strip(&grid),
        "7×5 buckets differ from one bucket"
    );
    assert!(
        strip(&one) == strip(&threaded),
        "sample-range split on 2 threads differs from one bucket"
    );
}
