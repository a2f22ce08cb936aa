use glam::{Vec2, Vec3A};

use super::*;

pub(super) fn dir(theta: f32, phi: f32) -> Vec3A {
    Vec3A::new(
        theta.sin() * phi.cos(),
        theta.sin() * phi.sin(),
        theta.cos(),
    )
}

/// Low-discrepancy-ish grid over [0,1)² for deterministic estimates.
pub(super) fn grid(n: usize) -> impl Iterator<Item = Vec2> {
    (0..n * n).map(move |i| {
        Vec2::new(
            ((i % n) as f32 + 0.5) / n as f32,
            ((i / n) as f32 + 0.5) / n as f32,
        )
    })
}

#[test]
fn fresnel_at_normal_incidence_matches_closed_form() {
    let (n, k) = (0.2f32, 3.9f32);
    let expect = ((n - 1.0).powi(2) + k * k) / ((n + 1.0).powi(2) + k * k);
    let got = fr_complex(1.0, Rgb::splat(n), Rgb::splat(k)).x;
    assert!((got - expect).abs() < 1e-5, "{got} vs {expect}");
    let r0 = ((1.5f32 - 1.0) / 2.5).powi(2);
    assert!((fr_dielectric(1.0, 1.5) - r0).abs() < 1e-6);
    assert_eq!(
        fr_dielectric(-0.1, 1.5),
        1.0,
        "total internal reflection from inside"
    );
}

#[test]
fn rough_conductor_sampling_matches_its_pdf_and_uniform_estimate() {
    for distrib in [
        Microfacet::TrowbridgeReitz(TrowbridgeReitz {
            alpha_x: 0.3,
            alpha_y: 0.15,
        }),
        Microfacet::Beckmann(Beckmann {
            alpha_x: 0.3,
            alpha_y: 0.15,
        }),
    ] {
        check_rough_conductor(distrib);
    }
}

fn check_rough_conductor(distrib: Microfacet) {
    let b = Bsdf::RoughConductor {
        eta: Rgb::new(0.2, 0.92, 1.1),
        k: Rgb::new(3.9, 2.45, 2.14),
        scale: Rgb::ONE,
        distrib,
    };
    let wo = dir(0.9, 0.4);
    let (mut by_sampling, mut n) = (0.0f64, 0);
    for u in grid(300) {
        if let Some(s) = b.sample(wo, 0.5, u) {
            let pdf = b.pdf(wo, s.wi);
            assert!(
                (pdf - s.pdf).abs() <= 1e-3 * s.pdf.max(1.0),
                "pdf {pdf} vs {}",
                s.pdf
            );
            by_sampling += (s.f.x * s.wi.z.abs() / s.pdf) as f64;
        }
        n += 1;
    }
    by_sampling /= n as f64;
    let mut uniform = 0.0f64;
    let m = 600;
    for u in grid(m) {
        let wi = dir((u.x).acos(), 2.0 * std::f32::consts::PI * u.y); // uniform hemisphere
        uniform += (b.f(wo, wi).x * wi.z * 2.0 * std::f32::consts::PI) as f64;
    }
    uniform /= (m * m) as f64;
    assert!(by_sampling < 1.0 && by_sampling > 0.5, "{by_sampling}");
    assert!(
        (by_sampling - uniform).abs() < 0.02 * uniform,
        "{by_sampling} vs {uniform}"
    );
}

#[test]
fn smooth_dielectric_conserves_energy_from_both_sides() {
    for (wo, eta) in [
        (dir(0.3, 1.0), 1.5f32),
        (dir(1.2, 2.0), 1.8),
        (-dir(0.4, 0.5), 1.5),
    ] {
        let mut total = 0.0;
        let n = 2000;
        for i in 0..n {
            let uc = (i as f32 + 0.5) / n as f32;
            let s = Bsdf::SmoothDielectric { eta }
                .sample(wo, uc, Vec2::ZERO)
                .unwrap();
            // Undo the radiance compression to compare energy.
            total += s.f.x * s.wi.z.abs() / s.pdf * s.eta * s.eta;
        }
        assert!(
            (total / n as f32 - 1.0).abs() < 1e-3,
            "{wo} {eta}: {}",
            total / n as f32
        );
    }
}

#[test]
fn total_internal_reflection_reflects_everything() {
    let wo = -dir(1.2, 0.0); // from inside, beyond the critical angle of 1.5
    for uc in [0.0, 0.5, 0.999] {
        let s = Bsdf::SmoothDielectric { eta: 1.5 }
            .sample(wo, uc, Vec2::ZERO)
            .unwrap();
        assert!(s.wi.z < 0.0 && (s.f.x * s.wi.z.abs() / s.pdf - 1.0).abs() < 1e-5);
    }
}

#[test]
fn eta_one_is_an_invisible_interface() {
    let wo = dir(0.7, 0.3);
    let s = Bsdf::SmoothDielectric { eta: 1.0 }
        .sample(wo, 0.0, Vec2::ZERO)
        .unwrap();
    assert!((s.wi + wo).length() < 1e-6);
    assert!((s.f.x * s.wi.z.abs() / s.pdf - 1.0).abs() < 1e-6);
}

#[test]
fn diffuse_reflects_its_albedo() {
    let b = Bsdf::Diffuse { r: Rgb::splat(0.5) };
    let wo = dir(0.5, 0.0);
    let mut e = 0.0;
    for u in grid(100) {
        let s = b.sample(wo, 0.0, u).unwrap();
        e += s.f.x * s.wi.z / s.pdf;
    }
    assert!((e / 10_000.0 - 0.5).abs() < 1e-4);
}

#[test]
fn trowbridge_reitz_normals_integrate_to_one_even_when_nearly_smooth() {
    for alpha in [0.01f32, 0.05, 0.3] {
        let d = TrowbridgeReitz {
            alpha_x: alpha,
            alpha_y: alpha,
        };
        // ∫ D(wm) cos θm dω over the hemisphere, on a grid dense near the pole.
        let n = 20_000;
        let mut sum = 0.0f64;
        for i in 0..n {
            let t = (i as f64 + 0.5) / n as f64;
            let theta = t * t * std::f64::consts::FRAC_PI_2;
            let dtheta = 2.0 * t / n as f64 * std::f64::consts::FRAC_PI_2;
            let wm = dir(theta as f32, 0.3);
            sum += d.d(wm) as f64 * theta.cos() * theta.sin() * dtheta * 2.0 * std::f64::consts::PI;
        }
        assert!((sum - 1.0).abs() < 0.01, "alpha {alpha}: {sum}");
    }
}

#[test]
fn nearly_smooth_conductor_reflects_at_most_its_fresnel() {
    let (eta, k) = (Rgb::new(0.2, 0.92, 1.1), Rgb::new(3.9, 2.45, 2.14));
    for (alpha, beckmann) in [(0.01f32, false), (0.05, false), (0.01, true), (0.05, true)] {
        let distrib = if beckmann {
            Microfacet::Beckmann(Beckmann {
                alpha_x: alpha,
                alpha_y: alpha,
            })
        } else {
            Microfacet::TrowbridgeReitz(TrowbridgeReitz {
                alpha_x: alpha,
                alpha_y: alpha,
            })
        };
        let b = Bsdf::RoughConductor {
            eta,
            k,
            scale: Rgb::ONE,
            distrib,
        };
        let wo = dir(0.6, 0.0);
        let (mut e, mut n) = (0.0f64, 0);
        for u in grid(200) {
            n += 1;
            if let Some(s) = b.sample(wo, 0.5, u) {
                e += (s.f.x * s.wi.z.abs() / s.pdf) as f64;
            }
        }
        let f0 = fr_complex(0.6f32.cos(), eta, k).x as f64;
        assert!(
            (e / n as f64) < f0 * 1.01 && (e / n as f64) > f0 * 0.9,
            "alpha {alpha}: {} vs {f0}",
            e / n as f64
        );
    }
}

#[test]
fn frame_around_a_normal_is_orthonormal_even_facing_down() {
    for n in [
        Vec3A::Z,
        -Vec3A::Z,
        Vec3A::new(1e-7, 1e-7, -1.0).normalize(),
        Vec3A::new(0.3, -0.8, 0.1).normalize(),
    ] {
        let f = Frame::around(n);
        assert_eq!(f.z, n);
        for (a, b) in [(f.x, f.y), (f.y, f.z), (f.z, f.x)] {
            assert!(a.dot(b).abs() < 1e-6, "{n}: {a} {b}");
        }
        for v in [f.x, f.y] {
            assert!((v.length() - 1.0).abs() < 1e-6, "{n}: {v}");
        }
        let w = Vec3A::new(0.2, 0.7, -0.4);
        assert!((f.to_world(f.to_local(w)) - w).length() < 1e-6);
    }
}

#[test]
fn only_unequal_roughness_makes_a_lobe_anisotropic() {
    let conductor = |alpha_x, alpha_y| Bsdf::RoughConductor {
        eta: Rgb::ONE,
        k: Rgb::ONE,
        scale: Rgb::ONE,
        distrib: Microfacet::TrowbridgeReitz(TrowbridgeReitz { alpha_x, alpha_y }),
    };
    assert!(conductor(0.3, 0.3).is_isotropic());
    assert!(!conductor(0.3, 0.1).is_isotropic());
    assert!(Bsdf::Diffuse { r: Rgb::ONE }.is_isotropic());
}

fn tr(alpha_x: f32, alpha_y: f32) -> Microfacet {
    Microfacet::TrowbridgeReitz(TrowbridgeReitz { alpha_x, alpha_y })
}

/// Uniform directions over the whole sphere, on a grid.
fn sphere(n: usize) -> impl Iterator<Item = Vec3A> {
    grid(n).map(|u| dir((1.0 - 2.0 * u.x).acos(), 2.0 * std::f32::consts::PI * u.y))
}

/// (E[f·cos/pdf] by sampling, ∫ f·cos by a uniform grid over the sphere), energy-like:
/// refraction's 1/η² radiance scaling taken out (η² for transmitted directions).
fn estimates(b: &Bsdf, wo: Vec3A, eta: f32) -> (f64, f64) {
    let unscale = |wi: Vec3A| {
        if same_hemisphere(wo, wi) {
            1.0
        } else if wo.z > 0.0 {
            eta * eta
        } else {
            1.0 / (eta * eta)
        }
    };
    let (mut sampled, mut n) = (0.0f64, 0);
    for (i, u) in grid(300).enumerate() {
        n += 1;
        let uc = ((i * 7919) % 1000) as f32 / 1000.0 + 0.0005;
        if let Some(s) = b.sample(wo, uc, u) {
            assert!(!s.specular);
            let pdf = b.pdf(wo, s.wi);
            assert!(
                (pdf - s.pdf).abs() <= 2e-3 * s.pdf.max(1.0),
                "pdf {pdf} vs {}",
                s.pdf
            );
            let f = b.f(wo, s.wi);
            assert!((f - s.f).abs().max_element() <= 2e-3 * s.f.max_element().max(1.0));
            sampled += (s.f.x * s.wi.z.abs() / s.pdf * unscale(s.wi)) as f64;
        }
    }
    let m = 700;
    let mut uniform = 0.0f64;
    for wi in sphere(m) {
        uniform += (b.f(wo, wi).x * wi.z.abs() * unscale(wi)) as f64;
    }
    (
        sampled / n as f64,
        uniform * 4.0 * std::f64::consts::PI / (m * m) as f64,
    )
}

#[test]
fn rough_dielectric_sampling_matches_its_pdf_f_and_conserves_energy() {
    for (eta, d, wo) in [
        (1.5f32, tr(0.3, 0.3), dir(0.5, 0.3)),
        (1.5, tr(0.3, 0.3), -dir(0.5, 0.3)),
        (1.33, tr(0.1, 0.4), dir(1.1, 2.0)),
        (1.5, tr(0.2, 0.2), -dir(0.9, 1.0)), // partly beyond the critical angle
    ] {
        let b = Bsdf::RoughDielectric { eta, distrib: d };
        let (sampled, uniform) = estimates(&b, wo, eta);
        // Single scattering on microfacets loses energy, never gains: most from inside
        // (measured 0.873 at 29° for α 0.3), where many microfacets reflect totally.
        assert!(sampled <= 1.001 && sampled > 0.85, "{eta} {wo}: {sampled}");
        assert!(
            (sampled - uniform).abs() < 0.02 * uniform,
            "{eta} {wo}: {sampled} vs {uniform}"
        );
    }
}

#[test]
fn rough_dielectric_obeys_generalized_reciprocity() {
    // f(wo, wi) / η(wo)² = f(wi, wo) / η(wi)², η the index on each direction's side.
    let eta = 1.5f32;
    let b = Bsdf::RoughDielectric {
        eta,
        distrib: tr(0.25, 0.4),
    };
    let side = |w: Vec3A| if w.z > 0.0 { 1.0 } else { eta };
    let mut nonzero = 0;
    for (wo, wi) in [
        (dir(0.4, 0.1), -dir(0.3, 2.9)),
        (dir(1.0, 0.5), -dir(0.2, 3.0)),
        (-dir(0.3, 1.0), dir(0.7, 4.0)),
        (dir(0.5, 0.0), dir(0.6, 3.0)),
        (-dir(0.5, 0.0), -dir(0.8, 2.5)),
    ] {
        let (a, c) = (b.f(wo, wi).x, b.f(wi, wo).x);
        let (a, c) = (a / side(wo).powi(2), c / side(wi).powi(2));
        assert!((a - c).abs() <= 1e-4 * a.max(c), "{wo} {wi}: {a} vs {c}");
        nonzero += usize::from(a > 0.0);
    }
    // Two of the pairs lie where no microfacet faces both directions (f = 0 both ways).
    assert!(nonzero >= 3, "{nonzero}");
}

fn layered(coat: Coat, base: Base, thickness: f32, albedo: f32, g: f32) -> Layered {
    Layered {
        coat,
        base,
        thickness,
        albedo: Rgb::splat(albedo),
        g,
        max_depth: 10,
        n_samples: 1,
    }
}

#[test]
fn an_invisible_coat_leaves_its_base_as_it_is() {
    let diffuse = Base::Diffuse {
        r: Rgb::new(0.2, 0.5, 0.9),
    };
    let cond = |distrib| Base::Conductor {
        eta: Rgb::new(0.2, 0.92, 1.1),
        k: Rgb::new(3.9, 2.45, 2.14),
        distrib,
    };
    let coat = Coat::new(1.0, Some(tr(0.3, 0.3)));
    assert!(coat.distrib.is_none(), "eta 1 is smooth however rough");
    let (wo, wi) = (dir(0.5, 0.2), dir(1.0, 2.5));
    for base in [diffuse, cond(Some(tr(0.3, 0.2)))] {
        let l = Bsdf::Layered(Box::new(layered(coat, base, f32::MIN_POSITIVE, 0.0, 0.0)));
        let plain = match base {
            Base::Diffuse { r } => Bsdf::Diffuse { r },
            Base::Conductor { eta, k, distrib } => Bsdf::RoughConductor {
                eta,
                k,
                scale: Rgb::ONE,
                distrib: distrib.unwrap(),
            },
        };
        for (a, b) in [(wo, wi), (wi, wo), (-wo, -wi)] {
            let (x, y) = (l.f(a, b), plain.f(a, b));
            assert!(
                (x - y).abs().max_element() < 1e-5 * y.max_element(),
                "{x} {y}"
            );
        }
        assert_eq!(l.f(wo, -wi), Rgb::ZERO);
    }
    let mirror = Bsdf::Layered(Box::new(layered(coat, cond(None), 1e-30, 0.0, 0.0)));
    assert!(mirror.is_specular());
    let s = mirror.sample(wo, 0.3, Vec2::new(0.2, 0.6)).unwrap();
    let expect = fr_complex(wo.z, Rgb::new(0.2, 0.92, 1.1), Rgb::new(3.9, 2.45, 2.14));
    assert!(s.specular && (s.wi - Vec3A::new(-wo.x, -wo.y, wo.z)).length() < 1e-6);
    assert!((s.f * s.wi.z / s.pdf - expect).abs().max_element() < 1e-5);
}

/// Mean of f·cos/pdf over sampled directions (the directional albedo).
fn sampled_albedo(b: &Bsdf, wo: Vec3A, n: usize) -> Rgb {
    let mut e = Rgb::ZERO;
    for (i, u) in grid(n).enumerate() {
        let uc = ((i * 7919) % 1009) as f32 / 1009.0;
        if let Some(s) = b.sample(wo, uc, u) {
            assert!(same_hemisphere(wo, s.wi));
            e += s.f * s.wi.z.abs() / s.pdf;
        }
    }
    e / (n * n) as f32
}

#[test]
fn a_white_coated_diffuse_without_absorption_reflects_everything() {
    let white = Base::Diffuse { r: Rgb::ONE };
    let no_absorption = |coat, thickness, albedo, g| {
        let mut l = layered(coat, white, thickness, albedo, g);
        // Enough events that truncation loses nothing measurable.
        l.max_depth = 10_000;
        Bsdf::Layered(Box::new(l))
    };
    for (b, wo) in [
        (
            no_absorption(Coat::new(1.5, None), 1e-30, 0.0, 0.0),
            dir(0.3, 0.0),
        ),
        (
            no_absorption(Coat::new(1.5, None), 1e-30, 0.0, 0.0),
            -dir(1.2, 0.0),
        ),
        (
            no_absorption(Coat::new(1.5, None), 0.5, 1.0, 0.5),
            dir(0.8, 0.0),
        ),
        (
            no_absorption(Coat::new(1.33, None), 1.0, 1.0, -0.3),
            dir(0.2, 0.0),
        ),
    ] {
        let e = sampled_albedo(&b, wo, 200);
        assert!((e.x - 1.0).abs() < 0.01, "{wo}: {e}");
    }
    // A rough coat loses what single-scattering microfacets lose at each visit, most
    // from inside (see the rough dielectric's test): measured 0.703 here, which pbrt-v4
    // shares (the rough coated scenes of tests/pbrt_materials.rs agree within 0.3 %).
    let rough = no_absorption(Coat::new(1.5, Some(tr(0.3, 0.3))), 1e-30, 0.0, 0.0);
    let e = sampled_albedo(&rough, dir(0.5, 0.0), 200);
    assert!(e.x < 0.75 && e.x > 0.65, "{e}");
}

#[test]
fn layered_sampling_agrees_with_its_f_and_pdf() {
    let cases = [
        layered(
            Coat::new(1.5, Some(tr(0.3, 0.3))),
            Base::Diffuse { r: Rgb::splat(0.7) },
            0.2,
            0.8,
            0.3,
        ),
        layered(
            Coat::new(1.5, Some(tr(0.15, 0.15))),
            Base::Conductor {
                eta: Rgb::splat(0.2 / 1.5),
                k: Rgb::splat(3.0 / 1.5),
                distrib: Some(tr(0.4, 0.4)),
            },
            0.01,
            0.0,
            0.0,
        ),
    ];
    for l in cases {
        let b = Bsdf::Layered(Box::new(l));
        let wo = dir(0.6, 0.4);
        let n = 150;
        // Sampled albedo against ∫ f cos over the hemisphere; pdf as reported.
        let mut sampled = 0.0f64;
        for (i, u) in grid(n).enumerate() {
            let uc = ((i * 7919) % 1009) as f32 / 1009.0;
            if let Some(s) = b.sample(wo, uc, u) {
                if !s.specular {
                    assert_eq!(b.pdf(wo, s.wi).to_bits(), s.pdf.to_bits());
                }
                sampled += (s.f.x * s.wi.z.abs() / s.pdf) as f64;
            }
        }
        sampled /= (n * n) as f64;
        let m = 300;
        let mut uniform = 0.0f64;
        for u in grid(m) {
            let wi = dir(u.x.acos(), 2.0 * std::f32::consts::PI * u.y);
            uniform += (b.f(wo, wi).x * wi.z) as f64;
            let pdf = b.pdf(wo, wi);
            assert!(pdf > 0.0 && pdf.is_finite(), "{wi}: {pdf}");
        }
        let uniform = uniform * 2.0 * std::f64::consts::PI / (m * m) as f64;
        eprintln!("sampled {sampled} vs f integrated {uniform}");
        assert!(sampled < 1.0 && sampled > 0.2, "{sampled}");
        // Two estimators of one BSDF, not quite the same one: f's walks connect to wi
        // with pbrt-v4's MIS weights (which need not sum to one across the coat) and
        // count one event more before `maxdepth` cuts them (measured: within 7 %).
        assert!(
            (sampled - uniform).abs() < 0.1 * uniform,
            "{sampled} vs {uniform}"
        );
        // Deterministic: the same arguments give the same bits.
        let (a, c) = (b.f(wo, dir(0.3, 2.0)), b.f(wo, dir(0.3, 2.0)));
        assert_eq!(
            a.to_array().map(f32::to_bits),
            c.to_array().map(f32::to_bits)
        );
    }
}

#[test]
fn layered_f_is_reciprocal_within_noise() {
    let mut l = layered(
        Coat::new(1.5, Some(tr(0.2, 0.2))),
        Base::Diffuse { r: Rgb::splat(0.8) },
        0.3,
        0.6,
        0.2,
    );
    l.n_samples = 4096;
    let b = Bsdf::Layered(Box::new(l));
    for (wo, wi) in [
        (dir(0.3, 0.0), dir(1.1, 2.0)),
        (dir(0.9, 1.0), dir(0.1, 4.0)),
        (dir(1.3, 0.5), dir(0.6, 0.6)),
    ] {
        let (a, c) = (b.f(wo, wi).x, b.f(wi, wo).x);
        eprintln!("{wo} {wi}: {a} vs {c}");
        // Measured within 8 % at 4096 walks each (pbrt-v4's estimator is not exactly
        // reciprocal: its MIS weights between coat and base are not symmetric).
        assert!((a - c).abs() < 0.12 * a.max(c), "{wo} {wi}: {a} vs {c}");
    }
}

#[test]
fn a_bsdf_stays_as_small_as_before_layered_materials() {
    // 52 bytes before the layered BSDF (the rough conductor's three colours and its
    // microfacets), 88 with the layered one held by value; boxed it costs the pointer's
    // alignment alone.
    assert!(
        std::mem::size_of::<Bsdf>() <= BSDF_MAX_BYTES,
        "Bsdf is {} bytes",
        std::mem::size_of::<Bsdf>()
    );
    assert!(std::mem::size_of::<Option<Bsdf>>() <= BSDF_MAX_BYTES);
}
