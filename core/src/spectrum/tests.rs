//! Tests of the spectral foundations: pure math, checked against known values and against each
//! other (fit ↔ integration, sampler ↔ exact integral, sensor ↔ RGB).

use super::cie::{N_CIE, cmf_at, d65, daylight_for_temperature, spectrum_xyz};
use super::color::xyz_to_xy;
use super::rgb2spec::{fit_exact, rgb_of_polynomial};
use super::sampled::{sample_visible_wavelength, visible_wavelength_pdf};
use super::spectra::planck;
use super::*;

fn srgb() -> &'static ColorSpace {
    ColorSpaceId::Srgb.get()
}

/// Colour under the colour space's illuminant of reflectance `s` (1 nm sums, f64).
fn rgb_under_illuminant(cs: &ColorSpace, s: impl Fn(f32) -> f32) -> [f64; 3] {
    let illum = cs.illuminant.values();
    let xyz = spectrum_xyz(|i| s(LAMBDA_MIN + i as f32) as f64 * illum[i] as f64);
    let m = cs.xyz_from_rgb_f64.inverse();
    (m * glam::DVec3::from(xyz)).to_array()
}

fn max_abs_diff(a: [f64; 3], b: [f32; 3]) -> f64 {
    (0..3)
        .map(|k| (a[k] - b[k] as f64).abs())
        .fold(0.0, f64::max)
}

#[test]
fn cie_y_integrates_to_pbrts_constant() {
    let sum: f64 = (0..N_CIE).map(|i| cmf_at(i)[1] as f64).sum();
    assert!((sum - 106.856895).abs() < 1e-4, "Σȳ = {sum}");
    // Equal-energy white has X = Y = Z ≈ 1 (CIE's observer is normalised so).
    let e = spectrum_xyz(|_| 1.0);
    for c in e {
        assert!((c - 1.0).abs() < 5e-4, "{e:?}");
    }
}

#[test]
fn d65_white_point() {
    let xyz = DenseSpectrum::from_fn(d65).xyz();
    let (x, y) = xyz_to_xy(xyz);
    assert!(
        (x - 0.31272).abs() < 5e-5 && (y - 0.32903).abs() < 5e-5,
        "D65 xy {x} {y}"
    );
    let w = srgb().white_xyz;
    assert!(
        (w[1] - 1.0).abs() < 1e-6 && (w[0] - 0.9505).abs() < 1e-3 && (w[2] - 1.089).abs() < 2e-3,
        "{w:?}"
    );
    // Published D65 values at 5 nm points (CIE 15) are the table's.
    assert_eq!(d65(560.0), 100.0);
    assert_eq!(d65(830.0), 60.3125);
    assert!((d65(562.5) - (100.0 + 98.1671) / 2.0).abs() < 1e-4);
}

#[test]
fn srgb_matrices_match_the_standard() {
    let cs = srgb();
    // IEC 61966-2-1's XYZ → sRGB (its white is rounded D65, ours the table's: 1e-3).
    let std = [
        [3.2406, -1.5372, -0.4986],
        [-0.9689, 1.8758, 0.0415],
        [0.0557, -0.2040, 1.0570],
    ];
    let m = cs.rgb_from_xyz.transpose().to_cols_array_2d();
    for r in 0..3 {
        for c in 0..3 {
            assert!((m[r][c] - std[r][c]).abs() < 2e-3, "{m:?}");
        }
    }
    for id in ColorSpaceId::ALL {
        let cs = id.get();
        let w = cs.to_rgb(cs.white_xyz.map(|v| v as f32));
        for c in w {
            assert!((c - 1.0).abs() < 1e-5, "{id:?} white → {w:?}");
        }
        let back = cs.to_xyz(cs.to_rgb([0.2, 0.3, 0.4]));
        assert!(max_abs_diff([0.2, 0.3, 0.4], back) < 1e-5);
        assert_eq!(ColorSpaceId::from_name(id.name()), Some(id));
    }
    // Rec.2020's luminance coefficients (BT.2020: 0.2627, 0.6780, 0.0593).
    let y = ColorSpaceId::Rec2020.get().xyz_from_rgb.row(1);
    assert!(
        (y.x - 0.2627).abs() < 5e-4 && (y.y - 0.6780).abs() < 5e-4 && (y.z - 0.0593).abs() < 5e-4
    );
}

#[test]
fn white_and_grey_albedo_are_flat() {
    let cs = srgb();
    let w = RgbAlbedoSpectrum::new(cs, [1.0, 1.0, 1.0]);
    let g = RgbAlbedoSpectrum::new(cs, [0.5, 0.5, 0.5]);
    let z = RgbAlbedoSpectrum::new(cs, [0.0, 0.0, 0.0]);
    for l in (360..=830).step_by(10) {
        assert_eq!(w.eval(l as f32), 1.0);
        assert!((g.eval(l as f32) - 0.5).abs() < 1e-6);
        assert_eq!(z.eval(l as f32), 0.0);
    }
    // A near-white is almost flat.
    let nw = RgbAlbedoSpectrum::new(cs, [0.99, 0.98, 0.99]);
    for l in (400..=700).step_by(10) {
        assert!(
            (nw.eval(l as f32) - 0.985).abs() < 0.03,
            "{l}: {}",
            nw.eval(l as f32)
        );
    }
}

/// Round trip RGB → albedo spectrum → RGB under the illuminant, over a (steps + 1)³ grid. Returns (max error, max error where the exact fit itself reaches the RGB).
fn albedo_round_trip(cs: &ColorSpace, steps: usize) -> (f64, f64) {
    let (mut worst, mut worst_reachable) = (0.0f64, 0.0f64);
    for r in 0..=steps {
        for g in 0..=steps {
            for b in 0..=steps {
                let rgb = [r, g, b].map(|v| v as f32 / steps as f32);
                let s = RgbAlbedoSpectrum::new(cs, rgb);
                let err = max_abs_diff(rgb_under_illuminant(cs, |l| s.eval(l)), rgb);
                let exact = max_abs_diff(rgb_of_polynomial(cs, fit_exact(cs, rgb)), rgb);
                worst = worst.max(err);
                if exact < 1e-4 {
                    worst_reachable = worst_reachable.max(err);
                }
            }
        }
    }
    (worst, worst_reachable)
}

#[test]
fn lazy_columns_match_a_full_fill() {
    // A fresh table filled eagerly on 2 threads gives the lazily fitted values bit for bit.
    let cs = srgb();
    let lazy = RgbToSpectrumTable::build_res(cs, 16);
    let probe: Vec<[f32; 3]> = (0..50)
        .map(|i| [(i % 7) as f32 / 7.0, (i % 5) as f32 / 5.0, 0.9])
        .collect();
    let a: Vec<_> = probe.iter().map(|&p| lazy.lookup(p)).collect();
    assert!(lazy.columns_fitted().0 < lazy.columns_fitted().1);
    let full = RgbToSpectrumTable::build_res(cs, 16);
    full.fill(2);
    let b: Vec<_> = probe.iter().map(|&p| full.lookup(p)).collect();
    assert_eq!(a, b);
}

#[test]
fn albedo_round_trip_srgb() {
    // 11³ grid (all columns it touches fitted): max 4.7e-4, corners included. 6³ here (CI time).
    let (worst, reachable) = albedo_round_trip(srgb(), 5);
    eprintln!("srgb albedo round trip: max |Δrgb| {worst:.2e}, where reachable {reachable:.2e}");
    assert!(reachable < 1e-3, "{reachable}");
    assert!(worst < 1e-3, "{worst}");
}

#[test]
fn albedo_round_trip_other_spaces() {
    for id in [
        ColorSpaceId::Rec2020,
        ColorSpaceId::Aces2065_1,
        ColorSpaceId::DciP3,
    ] {
        let (worst, reachable) = albedo_round_trip(id.get(), 2);
        eprintln!(
            "{id:?} albedo round trip: max |Δrgb| {worst:.2e}, where reachable {reachable:.2e}"
        );
        assert!(reachable < 2e-3, "{id:?} {reachable}");
    }
}

#[test]
fn unbounded_and_illuminant_round_trip() {
    let cs = srgb();
    let mut worst = 0.0f64;
    for rgb in [
        [2.0, 1.0, 0.5],
        [10.0, 10.0, 10.0],
        [0.3, 4.0, 1.2],
        [1.5, 0.2, 7.0],
        [0.7, 0.7, 0.2],
    ] {
        let u = RgbUnboundedSpectrum::new(cs, rgb);
        let got = rgb_under_illuminant(cs, |l| u.eval(l));
        let rel =
            (0..3).map(|k| (got[k] - rgb[k] as f64).abs() / rgb[0].max(rgb[1]).max(rgb[2]) as f64);
        worst = worst.max(rel.fold(0.0, f64::max));
        // The illuminant spectrum's own colour (no extra illuminant) is the RGB.
        let e = RgbIlluminantSpectrum::new(cs, rgb);
        let xyz = spectrum_xyz(|i| e.eval(LAMBDA_MIN + i as f32) as f64);
        let got = (cs.xyz_from_rgb_f64.inverse() * glam::DVec3::from(xyz)).to_array();
        let rel =
            (0..3).map(|k| (got[k] - rgb[k] as f64).abs() / rgb[0].max(rgb[1]).max(rgb[2]) as f64);
        worst = worst.max(rel.fold(0.0, f64::max));
    }
    assert!(worst < 2e-3, "relative error {worst}");
    // Unbounded white is flat at its value.
    let w = RgbUnboundedSpectrum::new(cs, [3.0, 3.0, 3.0]);
    assert!((w.eval(450.0) - 3.0).abs() < 1e-5 && (w.eval(700.0) - 3.0).abs() < 1e-5);
    let black = RgbIlluminantSpectrum::new(cs, [0.0, 0.0, 0.0]);
    assert_eq!(black.eval(500.0), 0.0);
}

#[test]
fn blackbody_peak_and_wien() {
    for t in [2700.0f32, 4000.0, 6500.0, 7500.0] {
        let bb = BlackbodySpectrum::new(t);
        let peak = (WIEN_PEAK_NM / t as f64) as f32;
        assert!((bb.eval(peak) - 1.0).abs() < 1e-5, "{t}: {}", bb.eval(peak));
        // The maximum over a 0.1 nm grid is at Wien's λ = b/T.
        let (mut best, mut arg) = (0.0, 0.0);
        for i in 0..20000 {
            let l = 200.0 + i as f32 * 0.1;
            let v = planck(l, t);
            if v > best {
                (best, arg) = (v, l);
            }
        }
        assert!((arg - peak).abs() < 0.2, "{t}: argmax {arg}, Wien {peak}");
        assert!(bb.eval(peak - 20.0) < 1.0 && bb.eval(peak + 20.0) < 1.0);
    }
}
const WIEN_PEAK_NM: f64 = spectra::WIEN_B * 1e9;

#[test]
fn glass_indices_at_the_d_line() {
    let nd = |name: &str| named_spectrum(name).unwrap().eval(587.5618);
    // SCHOTT catalogue n_d.
    for (name, want) in [
        ("glass-BK7", 1.5168),
        ("glass-BAF10", 1.67003),
        ("glass-FK51A", 1.48656),
        ("glass-LASF9", 1.85025),
        ("glass-F5", 1.67271),
        ("glass-F10", 1.72828),
        ("glass-F11", 1.78472),
    ] {
        assert!(
            (nd(name) - want).abs() < 1e-4,
            "{name}: {} vs {want}",
            nd(name)
        );
    }
    let bk7 = named_spectrum("glass-BK7").unwrap();
    assert!(bk7.eval(400.0) > bk7.eval(700.0), "normal dispersion");
    // Brass (Querry): pbrt-v4's RGB fit of it is its values at 650, 550 and 450 nm.
    let (n, k) = (
        named_spectrum("metal-CuZn-eta").unwrap(),
        named_spectrum("metal-CuZn-k").unwrap(),
    );
    for (l, want_n, want_k) in [
        (650.0, 0.444, 3.695),
        (550.0, 0.527, 2.765),
        (450.0, 1.094, 1.829),
    ] {
        assert!(
            (n.eval(l) - want_n).abs() < 1e-3 && (k.eval(l) - want_k).abs() < 1e-3,
            "{l}"
        );
    }
    assert!(matches!(
        named_spectrum("canon_eos_100d_r"),
        Err(NamedSpectrumError::NoData(_))
    ));
    // Copper (luxpop) reflects red far more than blue at normal incidence: ≈ 0.96 at 700 nm,
    // ≈ 0.5 at 450 nm; aluminium ≈ 0.9 across the visible.
    let r0 = |name: &str, l: f32| {
        let (n, k) = (
            named_spectrum(&format!("metal-{name}-eta"))
                .unwrap()
                .eval(l),
            named_spectrum(&format!("metal-{name}-k")).unwrap().eval(l),
        );
        ((n - 1.0).powi(2) + k * k) / ((n + 1.0).powi(2) + k * k)
    };
    assert!(r0("Cu", 700.0) > 0.93 && (0.4..0.65).contains(&r0("Cu", 450.0)));
    for l in [450.0, 550.0, 650.0] {
        assert!(
            (0.85..0.95).contains(&r0("Al", l)),
            "Al {l}: {}",
            r0("Al", l)
        );
    }
    assert!(r0("TiO2", 600.0) > 0.15 && r0("MgO", 500.0) < 0.1);
    // Silver (luxpop) at 550 nm: n ≈ 0.125, k ≈ 3.34.
    let (n, k) = (
        named_spectrum("metal-Ag-eta").unwrap(),
        named_spectrum("metal-Ag-k").unwrap(),
    );
    assert!((0.1..0.15).contains(&n.eval(550.0)) && (3.2..3.5).contains(&k.eval(550.0)));
    // Normal-incidence reflectance of silver at 550 nm ≈ 0.96.
    let r = ((n.eval(550.0) - 1.0).powi(2) + k.eval(550.0).powi(2))
        / ((n.eval(550.0) + 1.0).powi(2) + k.eval(550.0).powi(2));
    assert!((r - 0.96).abs() < 0.01, "{r}");
    assert!(matches!(
        named_spectrum("metal-Zz-eta"),
        Err(NamedSpectrumError::Unknown(_))
    ));
    assert!(matches!(
        named_spectrum("stdillum-D65"),
        Ok(Spectrum::Illuminant(_))
    ));
}

#[test]
fn vis_constants_are_derived() {
    let (t0, t1, norm) = super::sampled::vis_constants();
    let (l0, l1, ln) = super::sampled::VIS_LITERALS;
    assert!((t0 - l0 as f64).abs() < 1e-7 && (t1 - l1 as f64).abs() < 1e-7);
    assert!((norm - ln as f64).abs() < 1e-10);
}

#[test]
fn visible_sampler_is_a_density_and_its_inverse_cdf() {
    // ∫p = 1 (midpoint rule at 0.01 nm).
    let n = 47000;
    let integral: f64 = (0..n)
        .map(|i| visible_wavelength_pdf(360.0 + (i as f32 + 0.5) * 0.01) as f64 * 0.01)
        .sum();
    assert!((integral - 1.0).abs() < 2e-5, "{integral}");
    assert_eq!(sample_visible_wavelength(0.0), 360.0);
    assert!((sample_visible_wavelength(1.0) - 830.0).abs() < 1e-3);
    // dλ/du = 1/p.
    for u in [0.1f32, 0.3, 0.5, 0.7, 0.9] {
        let h = 1e-3;
        let d = (sample_visible_wavelength(u + h) - sample_visible_wavelength(u - h)) / (2.0 * h);
        let p = visible_wavelength_pdf(sample_visible_wavelength(u));
        assert!((d * p - 1.0).abs() < 2e-3, "u {u}: {}", d * p);
    }
    // pbrt-v4's published closed form: p(λ) = 0.0039398042 / cosh²(0.0072 (λ − 538)).
    let c = (0.0072f64 * (500.0 - 538.0)).cosh();
    assert!((visible_wavelength_pdf(500.0) as f64 - 0.0039398042 / (c * c)).abs() < 1e-9);
    // N_SAMPLES wavelengths, stratified: u + i/N.
    let w = SampledWavelengths::sample_visible(0.1);
    for i in 0..N_SAMPLES {
        let u = 0.1 + i as f32 / N_SAMPLES as f32;
        assert_eq!(w.get(i), sample_visible_wavelength(u));
        let p = visible_wavelength_pdf(w.get(i));
        assert!(
            (w.pdf()[i] / p - 1.0).abs() < 1e-5,
            "{i}: {} vs {p}",
            w.pdf()[i]
        );
    }
}

/// Sensor XYZ of spectrum `s` estimated with `n` stratified wavelength samples.
fn mc_sensor(
    sensor: &Sensor,
    n: usize,
    s: impl Fn(&SampledWavelengths) -> SampledSpectrum,
    terminate: bool,
) -> [f64; 3] {
    let mut acc = [0.0f64; 3];
    for j in 0..n {
        let mut w = SampledWavelengths::sample_visible((j as f32 + 0.5) / n as f32);
        if terminate {
            w.terminate_secondary();
        }
        let rgb = sensor.sensor_rgb(s(&w), &w);
        for k in 0..3 {
            acc[k] += rgb[k] as f64 / n as f64;
        }
    }
    acc
}

#[test]
fn wavelength_sampler_is_unbiased() {
    let sensor = Sensor::default_srgb();
    // Constant 1: the sensor's XYZ estimates Σ x̄ȳz̄ (≈ ∫ at 1 nm; the tables are nearest-sample).
    let exact: [f64; 3] = std::array::from_fn(|k| (0..N_CIE).map(|i| cmf_at(i)[k] as f64).sum());
    for terminate in [false, true] {
        let est = mc_sensor(&sensor, 1 << 16, |_| SampledSpectrum::splat(1.0), terminate);
        for k in 0..3 {
            let rel = (est[k] - exact[k]).abs() / exact[k];
            assert!(
                rel < 2e-3,
                "terminate {terminate}, channel {k}: {} vs {}",
                est[k],
                exact[k]
            );
        }
    }
}

#[test]
fn terminate_secondary_keeps_the_hero() {
    let mut w = SampledWavelengths::sample_visible(0.3);
    let p0 = w.pdf()[0];
    w.terminate_secondary();
    assert_eq!(w.pdf().0, [p0 / 3.0, 0.0, 0.0]);
    w.terminate_secondary();
    assert_eq!(w.pdf()[0], p0 / 3.0);
    assert!(w.secondary_terminated());
    let s = SampledSpectrum([1.0, 2.0, 3.0]).safe_div(w.pdf());
    assert_eq!(&s.0[1..], &[0.0, 0.0]);
}

#[test]
fn sensor_gives_an_illuminants_rgb() {
    let cs = srgb();
    let sensor = Sensor::cie1931(cs, 0.0, 1.0, 100.0);
    for rgb in [[1.0f32, 1.0, 1.0], [0.8, 0.3, 0.1], [0.2, 0.5, 2.0]] {
        let e = RgbIlluminantSpectrum::new(cs, rgb);
        // pbrt-v4's lights divide by the illuminant's photometric integral.
        let k = 1.0 / photometric(|l| cs.illuminant.eval(l));
        let n = 1 << 14;
        let mut acc = [0.0f64; 3];
        for j in 0..n {
            let w = SampledWavelengths::sample_visible((j as f32 + 0.5) / n as f32);
            let out = sensor.to_output_rgb(e.sample(&w) * k, &w);
            for c in 0..3 {
                acc[c] += out[c] as f64 / n as f64;
            }
        }
        let m = rgb[0].max(rgb[1]).max(rgb[2]) as f64;
        for c in 0..3 {
            assert!(
                (acc[c] - rgb[c] as f64).abs() / m < 3e-3,
                "{rgb:?} → {acc:?}"
            );
        }
    }
}

#[test]
fn white_balance_maps_white_to_white() {
    let cs = srgb();
    let src = xyz_to_xy(daylight_for_temperature(3200.0).xyz());
    let m = white_balance(src, cs.white_xy());
    let out = m * color::xy_to_xyz(src.0, src.1);
    let want = color::xy_to_xyz(cs.white_xy().0, cs.white_xy().1);
    assert!((out - want).abs().max_element() < 1e-9, "{out} vs {want}");
    // 6500 K daylight is D65 (CCT 6504 K): white balance to sRGB is nearly the identity.
    let s = Sensor::cie1931(cs, 6500.0, 1.0, 100.0);
    let d = (s.output_from_sensor - cs.rgb_from_xyz)
        .abs()
        .to_cols_array();
    assert!(d.iter().all(|&v| v < 5e-3), "{d:?}");
    // A 3200 K balance makes a 3200 K blackbody-ish daylight neutral.
    let warm = daylight_for_temperature(4000.0);
    let s = Sensor::cie1931(cs, 4000.0, 1.0, 100.0);
    let xyz = warm.xyz().map(|v| v as f32);
    let rgb = (s.output_from_sensor * glam::Vec3::from(xyz)).to_array();
    assert!(
        (rgb[0] / rgb[1] - 1.0).abs() < 1e-3 && (rgb[2] / rgb[1] - 1.0).abs() < 1e-3,
        "{rgb:?}"
    );
    // Imaging ratio: exposure × ISO / 100.
    assert_eq!(Sensor::cie1931(cs, 0.0, 0.5, 400.0).imaging_ratio, 2.0);
}

/// Thread CPU seconds (the host is shared: wall time would count other processes).
fn cpu_s() -> f64 {
    crate::cputime::thread_cpu_s().unwrap_or(0.0)
}

#[test]
#[ignore = "micro-benchmark and table figures: cargo test -p rayfarm-core --release spectrum::tests::bench -- --ignored --nocapture"]
fn bench() {
    let cs = ColorSpaceId::Srgb.get();
    let tab = cs.rgb_to_spectrum_table();
    let t = cpu_s();
    let _ = tab.lookup([0.3, 0.5, 0.7]);
    eprintln!(
        "first lookup (fits 4 columns of {} z): {:.1} ms CPU",
        tab.res(),
        (cpu_s() - t) * 1e3
    );
    let t = crate::cputime::process_cpu_s().unwrap_or(0.0);
    tab.fill(1);
    eprintln!(
        "whole {}³×3 table ({} KiB), 1 thread: {:.2} s CPU",
        tab.res(),
        tab.size_bytes() / 1024,
        crate::cputime::process_cpu_s().unwrap_or(0.0) - t
    );
    let small = RgbToSpectrumTable::build_res(cs, 32);
    let t = crate::cputime::process_cpu_s().unwrap_or(0.0);
    small.fill(1);
    eprintln!(
        "32³×3 table, 1 thread: {:.2} s CPU",
        crate::cputime::process_cpu_s().unwrap_or(0.0) - t
    );
    // Table vs exact fit over a pseudo-random set.
    let (mut worst64, mut worst32, mut worst_fit) = (0.0f64, 0.0f64, 0.0f64);
    let mut x = 12345u64;
    let mut rnd = || {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (x >> 40) as f32 / (1u64 << 24) as f32
    };
    for _ in 0..2000 {
        let rgb = [rnd(), rnd(), rnd()];
        let exact = fit_exact(cs, rgb);
        let e = rgb_of_polynomial(cs, exact);
        worst_fit = worst_fit.max(max_abs_diff(e, rgb));
        let a = rgb_of_polynomial(cs, tab.lookup(rgb));
        let b = rgb_of_polynomial(cs, small.lookup(rgb));
        worst64 = worst64.max(max_abs_diff(a, e.map(|v| v as f32)));
        worst32 = worst32.max(max_abs_diff(b, e.map(|v| v as f32)));
    }
    eprintln!(
        "2000 random RGBs: exact fit reaches rgb within {worst_fit:.2e}; table vs exact fit (Δrgb): 64³ {worst64:.2e}, 32³ {worst32:.2e}"
    );
    // Lookup cost.
    let n = 2_000_000;
    let inputs: Vec<[f32; 3]> = (0..1024).map(|_| [rnd(), rnd(), rnd()]).collect();
    let t = cpu_s();
    let mut sink = 0.0f32;
    for i in 0..n {
        let p = RgbAlbedoSpectrum::new(cs, inputs[i & 1023]);
        sink += p.poly.c2;
    }
    let lookup_ns = (cpu_s() - t) * 1e9 / n as f64;
    let hot: Vec<[f32; 3]> = inputs[..8].to_vec();
    let t = cpu_s();
    for i in 0..n {
        sink += RgbAlbedoSpectrum::new(cs, hot[i & 7]).poly.c1;
    }
    let hot_ns = (cpu_s() - t) * 1e9 / n as f64;
    let w = SampledWavelengths::sample_visible(0.37);
    let t = cpu_s();
    for i in 0..n {
        let p = RgbAlbedoSpectrum::new(cs, inputs[i & 1023]);
        sink += p.sample(&w)[0];
    }
    let lookup_sample_ns = (cpu_s() - t) * 1e9 / n as f64;
    let sensor = Sensor::default_srgb();
    let t = cpu_s();
    for i in 0..n {
        let w = SampledWavelengths::sample_visible((i & 1023) as f32 / 1024.0);
        let rgb = sensor.to_output_rgb(SampledSpectrum::splat(1.0), &w);
        sink += rgb[1];
    }
    let sensor_ns = (cpu_s() - t) * 1e9 / n as f64;
    eprintln!(
        "RGB→albedo lookup {lookup_ns:.1} ns (1024 random RGBs), {hot_ns:.1} ns (8 RGBs, cache-hot); + eval at 4 λ {lookup_sample_ns:.1} ns; sample_visible + sensor → output RGB {sensor_ns:.1} ns (sink {sink})"
    );
}
