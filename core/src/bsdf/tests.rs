use glam::{Vec2, Vec3A};

use super::*;

fn dir(theta: f32, phi: f32) -> Vec3A {
    Vec3A::new(
        theta.sin() * phi.cos(),
        theta.sin() * phi.sin(),
        theta.cos(),
    )
}

/// Low-discrepancy-ish grid over [0,1)² for deterministic estimates.
fn grid(n: usize) -> impl Iterator<Item = Vec2> {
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
