//! Hard cases for light transport, scene-level: dielectric interfaces (an index-matched
//! slab, total internal reflection), white furnaces with a dielectric and a white
//! conductor, and fireflies from a tiny light of enormous radiance, counted and clamped.

mod hard_support;

use glam::{Mat4, Vec3};
use hard_support::*;
use rayfarm_core::description::*;
use rayfarm_core::render::render_bucket;
use rayfarm_core::{AssetStore, Bucket, Rect, SampleRange, Scene};

/// A diffuse backdrop and sphere lit by a point light and a dim environment, seen from the
/// origin; `slab` (if any) is a 6 × 6 × 0.5 box of it between the camera and the scene.
fn slab_scene(slab: Option<MaterialDesc>, assets: &mut AssetStore) -> SceneDescription {
    let mut materials = vec![diffuse(0.8), diffuse(0.4)];
    let mut shapes = vec![
        shape(
            ShapeKind::Disk {
                height: 0.0,
                radius: 5.0,
                inner_radius: 0.0,
            },
            Mat4::from_translation(Vec3::new(0.0, 0.0, 6.0)),
            0,
        ),
        shape(
            ShapeKind::Sphere { radius: 0.6 },
            Mat4::from_translation(Vec3::new(0.5, 0.3, 4.0)),
            1,
        ),
    ];
    if let Some(m) = slab {
        materials.push(m);
        shapes.push(shape(
            box_mesh(Vec3::new(-3.0, -3.0, 1.5), Vec3::new(3.0, 3.0, 2.0), assets),
            Mat4::IDENTITY,
            2,
        ));
    }
    let lights = vec![
        LightDesc::Point {
            spectrum: None,
            position: Vec3::new(-1.0, 1.5, 3.0),
            intensity: Vec3::splat(6.0),
        },
        LightDesc::Infinite {
            spectrum: None,
            radiance: Vec3::splat(0.2),
        },
    ];
    let mut desc = scene(shapes, materials, lights, 24, 256);
    // Independent samples: the per-pixel variance estimate is then honest (Sobol's
    // stratification makes it several times the true error) and the χ² test calibrated.
    desc.sampler.kind = SamplerKind::Independent;
    desc
}

#[test]
fn a_glass_slab_of_eta_1_renders_as_no_slab_within_noise() {
    let mut assets = AssetStore::default();
    let (none, _) = render(&slab_scene(None, &mut assets), &assets);
    // Different seeds: the two renders' noise is independent.
    let mut desc = slab_scene(Some(glass(1.0)), &mut assets);
    desc.sampler.seed = 1;
    let (matched, _) = render(&desc, &assets);
    desc = slab_scene(Some(glass(1.5)), &mut assets);
    desc.sampler.seed = 2;
    let (glass_slab, _) = render(&desc, &assets);
    assert_eq!(matched.bad_samples(), 0);
    let chi2 = chi2_per_pixel(&none, &matched);
    let z = mean_difference_z(&none, &matched);
    let chi2_glass = chi2_per_pixel(&none, &glass_slab);
    let z_glass = mean_difference_z(&none, &glass_slab);
    eprintln!(
        "χ²/pixel: eta 1 {chi2:.3}, eta 1.5 {chi2_glass:.3}; mean z: eta 1 {:.2}, eta 1.5 {:.2}",
        z[1], z_glass[1]
    );
    // Same image: χ² per degree of freedom near 1 (1728 pixel channels: σ = √(2/1728)
    // = 0.034, so 1.15 is over 4σ), and the image means agree within 4 standard errors.
    assert!(
        chi2 < 1.15,
        "χ²/pixel {chi2}: the eta-1 slab changes the image"
    );
    assert!(z.iter().all(|z| z.abs() < 4.0), "mean difference z {z:?}");
    // The χ² test can tell: a real glass slab (light reflected off both faces, the image
    // shifted) fails it (measured 1.56). Its mean alone moves less (z 3.6: the slab
    // reflects the environment back as it dims the scene).
    assert!(
        chi2_glass > 1.3,
        "χ²/pixel {chi2_glass}, z {z_glass:?}: the test cannot see a glass slab"
    );
}

/// Offset of the camera from the centre of the glass sphere (radius 1) it sits in.
const INSIDE_OFFSET: f32 = 0.7;

/// The camera inside a glass sphere of radius 1, [`INSIDE_OFFSET`] from its centre along
/// −x, in a uniform white environment of radiance 1.
fn inside_glass_sphere(eta: f32) -> SceneDescription {
    let shapes = vec![shape(
        ShapeKind::Sphere { radius: 1.0 },
        Mat4::from_translation(Vec3::new(-INSIDE_OFFSET, 0.0, 0.0)),
        0,
    )];
    let lights = vec![LightDesc::Infinite {
        spectrum: None,
        radiance: Vec3::ONE,
    }];
    let mut desc = scene(shapes, vec![glass(eta)], lights, 16, 64);
    // Wide enough that the image spans the critical angle (sin i from 0.49 to 0.7).
    desc.camera.fov_deg = 90.0;
    desc
}

#[test]
fn total_internal_reflection_traps_what_it_should_and_lets_the_rest_out_at_eta_squared() {
    // Inside a sphere every chord of a ray meets the wall at the same angle i, with
    // sin i = offset · |d × x̂| for a camera ray d from a point `offset` off the centre.
    // Beyond the critical angle (sin i > 1/η) a ray reflects totally forever: the
    // environment can never reach it, and the pixel must be black (any leak would show).
    // Below it, the ray leaves after partial reflections, and refraction scales radiance
    // by η² (pbrt-v4's 1/η'² on the way out): the pixel is η² = 2.25 exactly, up to
    // Russian-roulette noise. The image straddles the critical angle.
    let eta = 1.5f32;
    let (film, _) = render(&inside_glass_sphere(eta), &AssetStore::default());
    assert_eq!(film.bad_samples(), 0);
    let (w, h) = (film.width(), film.height());
    let t = (45f32).to_radians().tan();
    let sin_i = |fx: f32, fy: f32| {
        let d = Vec3::new(
            t * (2.0 * fx / w as f32 - 1.0),
            t * (1.0 - 2.0 * fy / h as f32),
            1.0,
        )
        .normalize();
        INSIDE_OFFSET * d.cross(Vec3::X).length()
    };
    let (mut trapped, mut free, mut free_sum) = (0, 0, 0.0);
    for y in 0..h {
        for x in 0..w {
            let corners = [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)]
                .map(|(dx, dy)| sin_i(x as f32 + dx, y as f32 + dy));
            let v = film.pixel(x, y).value();
            if corners.iter().all(|&s| s > 1.0 / eta) {
                trapped += 1;
                assert_eq!(
                    v, [0.0; 3],
                    "pixel ({x}, {y}) beyond the critical angle is lit"
                );
            } else if corners.iter().all(|&s| s < 1.0 / eta) {
                free += 1;
                free_sum += v[1];
                assert!(
                    (v[1] / 2.25 - 1.0).abs() < 0.1,
                    "pixel ({x}, {y}) is {v:?}, want 2.25"
                );
            }
        }
    }
    assert!(
        trapped > 20 && free > 20,
        "{trapped} trapped and {free} free pixels"
    );
    let mean = free_sum / free as f64;
    eprintln!("{trapped} trapped pixels black; {free} free pixels average {mean:.4}");
    assert!(
        (mean / 2.25 - 1.0).abs() < 0.01,
        "free pixels average {mean}, want 2.25"
    );
}

/// A unit sphere of `material` at distance 4, filling most of the view, in a uniform
/// white environment.
fn furnace(material: MaterialDesc) -> SceneDescription {
    let shapes = vec![shape(
        ShapeKind::Sphere { radius: 1.0 },
        Mat4::from_translation(Vec3::new(0.0, 0.0, 3.0)),
        0,
    )];
    let lights = vec![LightDesc::Infinite {
        spectrum: None,
        radiance: Vec3::ONE,
    }];
    scene(shapes, vec![material], lights, 16, 64)
}

fn white_conductor(roughness: f32) -> MaterialDesc {
    MaterialDesc::Conductor {
        spec: ConductorSpec::Reflectance(RgbTexture::Constant(Vec3::ONE)),
        roughness: Roughness {
            u: roughness.into(),
            v: roughness.into(),
            remap: false,
            distribution: MicrofacetKind::TrowbridgeReitz,
        },
    }
}

/// Mean of the pixels whose centre ray meets the sphere (the rest see the environment
/// directly and prove nothing).
fn sphere_mean(desc: &SceneDescription) -> f64 {
    let (film, _) = render(desc, &AssetStore::default());
    assert_eq!(film.bad_samples(), 0);
    let (w, h) = (film.width(), film.height());
    let (mut s, mut n) = (0.0, 0);
    for y in 0..h {
        for x in 0..w {
            // tan(20°) at the film edge; the sphere subtends asin(1/3) = 19.5°.
            let (sx, sy) = (
                (2.0 * (x as f64 + 0.5) / w as f64 - 1.0) * 0.364,
                (2.0 * (y as f64 + 0.5) / h as f64 - 1.0) * 0.364,
            );
            if (sx * sx + sy * sy).sqrt() < 0.3 {
                s += film.pixel(x, y).value().iter().sum::<f64>() / 3.0;
                n += 1;
            }
        }
    }
    assert!(n > 50, "only {n} pixels on the sphere");
    s / n as f64
}

#[test]
fn white_furnace_with_a_glass_sphere_conserves_energy_within_one_percent() {
    for eta in [1.5, 2.4, 1.0 / 1.33] {
        let m = sphere_mean(&furnace(glass(eta)));
        eprintln!("glass eta {eta}: furnace mean {m:.5}");
        assert!((m - 1.0).abs() < 0.01, "eta {eta}: furnace mean {m}");
    }
}

#[test]
fn white_furnace_with_a_white_conductor_sphere_conserves_energy_within_one_percent() {
    // pbrt's `reflectance` 1 (clamped to 0.9999: Fresnel ≥ 0.9999 at every angle).
    let smooth = sphere_mean(&furnace(white_conductor(0.0)));
    eprintln!("smooth white conductor: furnace mean {smooth:.5}");
    assert!((smooth - 1.0).abs() < 0.01, "smooth: {smooth}");
    // A rough one loses what single scattering misses, as pbrt-v4's does: at α = 0.05
    // under 1%; at α = 0.3, 8% of the normals seen at normal incidence are tilted past
    // 45° (P(tan²θm > 1) = α²/(1 + α²)) and reflect below the horizon, and masking takes
    // a few percent more (measured: 0.996 and 0.852). It must never create energy.
    for (alpha, floor) in [(0.05, 0.99), (0.3, 0.8)] {
        let rough = sphere_mean(&furnace(white_conductor(alpha)));
        eprintln!("white conductor α {alpha}: furnace mean {rough:.5}");
        assert!(
            rough < 1.01,
            "α {alpha}: the conductor creates energy: {rough}"
        );
        assert!(
            rough > floor,
            "α {alpha}: the conductor loses too much: {rough}"
        );
    }
    let (k0, _) = {
        // k = 0 with eta 1: an interface that reflects nothing; the sphere vanishes
        // into black (it neither reflects nor transmits), and nothing is NaN.
        let m = MaterialDesc::Conductor {
            spec: ConductorSpec::EtaK {
                eta: Vec3::ONE,
                k: Vec3::ZERO,
            },
            roughness: Roughness {
                u: 0.0.into(),
                v: 0.0.into(),
                remap: false,
                distribution: MicrofacetKind::TrowbridgeReitz,
            },
        };
        render(&furnace(m), &AssetStore::default())
    };
    assert_eq!(k0.bad_samples(), 0);
    assert!(all_finite(&k0));
}

/// A diffuse floor under a glass ball, lit by a tiny sphere light of enormous radiance
/// (as `water-caustic`): the caustic under the ball is found only when a diffuse bounce
/// happens to refract into the light, a rare sample worth thousands of pixel means.
fn caustic_scene(ball: MaterialDesc) -> SceneDescription {
    let floor = Mat4::from_translation(Vec3::new(0.0, -1.0, 4.0))
        * Mat4::from_rotation_x(-std::f32::consts::FRAC_PI_2);
    let shapes = vec![
        shape(
            ShapeKind::Disk {
                height: 0.0,
                radius: 6.0,
                inner_radius: 0.0,
            },
            floor,
            0,
        ),
        shape(
            ShapeKind::Sphere { radius: 0.5 },
            Mat4::from_translation(Vec3::new(0.0, -0.3, 4.0)),
            1,
        ),
        ShapeDesc {
            area_light: Some(AreaLightDesc {
                spectrum: None,
                power: None,
                image: None,
                radiance: Vec3::splat(1e3),
                two_sided: false,
            }),
            ..shape(
                ShapeKind::Sphere { radius: 0.1 },
                Mat4::from_translation(Vec3::new(0.3, 1.5, 4.0)),
                2,
            )
        },
    ];
    let mut desc = scene(
        shapes,
        vec![diffuse(0.5), ball, diffuse(0.0)],
        vec![],
        32,
        64,
    );
    desc.integrator.max_depth = 8;
    desc
}

#[test]
fn a_tiny_bright_light_through_glass_makes_fireflies_that_are_counted_and_none_without_glass() {
    let mut desc = caustic_scene(glass(1.5));
    desc.film.width = 64;
    desc.film.height = 64;
    let (film, stats) = render(&desc, &AssetStore::default());
    eprintln!("caustic through glass: {} fireflies", stats.fireflies);
    // The caustic's samples that refract into the light carry ~460: over the pixel's
    // n = 64 and over all its other samples together (~35). Measured: 7.
    assert!(
        stats.fireflies > 0,
        "{} fireflies counted in a caustic scene",
        stats.fireflies
    );
    assert_eq!(film.bad_samples(), 0);
    // Direct light from the same tiny light on a diffuse ball is sampled by next-event
    // estimation, which is smooth: no sample dominates a pixel.
    let mut desc = caustic_scene(diffuse(0.5));
    desc.film.width = 64;
    desc.film.height = 64;
    let (_, stats) = render(&desc, &AssetStore::default());
    assert_eq!(stats.fireflies, 0, "fireflies without a caustic");
}

/// Largest RGB component of any single camera sample: renders every sample index as its
/// own bucket, so each pixel of a block holds exactly one sample.
fn largest_sample_component(desc: &SceneDescription) -> f32 {
    let scene = Scene::build(desc, &AssetStore::default()).unwrap();
    let (w, h) = scene.resolution();
    let mut largest = 0.0f32;
    for i in 0..scene.spp() {
        let block = render_bucket(
            &scene,
            &Bucket {
                rect: Rect::full(w, h),
                samples: SampleRange {
                    start: i,
                    end: i + 1,
                },
            },
        );
        for p in &block.pixels {
            for v in p.value() {
                largest = largest.max(v as f32);
            }
        }
    }
    largest
}

#[test]
fn maxcomponentvalue_clamps_every_sample_only_when_the_scene_asks() {
    let mut desc = caustic_scene(glass(1.5));
    desc.film.width = 16;
    desc.film.height = 16;
    let unclamped = largest_sample_component(&desc);
    assert!(
        unclamped > 100.0,
        "no sample above 100 to clamp: {unclamped}"
    );
    desc.integrator.max_component_value = Some(10.0);
    let clamped = largest_sample_component(&desc);
    eprintln!("largest sample component: {unclamped} unclamped, {clamped} clamped at 10");
    // Fixed-point sums round to 2^-40; the division by the weight to an ulp.
    assert!(
        clamped <= 10.0 * (1.0 + 1e-6),
        "a sample exceeds 10: {clamped}"
    );
    assert!(clamped > 9.0, "the clamp did more than clamp: {clamped}");
}
