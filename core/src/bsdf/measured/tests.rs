use std::f32::consts::PI;

use glam::Vec3A;

use super::*;
use crate::bsdf::tests::{dir, grid};

/// The red-leaning Lambertian the tests (and the pbrt-v4 reference) use.
pub(super) const ALBEDO: [(f32, f32); 4] = [(400.0, 0.2), (500.0, 0.4), (600.0, 0.6), (700.0, 0.8)];

const RES: synth::Resolution = synth::Resolution {
    theta: 6,
    vndf: 32,
    values: 20,
};

/// Finer in θo for a glossy lobe: the visible normals' peak moves with wo, and between
/// slices the interpolated density follows it only roughly.
const GGX_RES: synth::Resolution = synth::Resolution {
    theta: 12,
    vndf: 24,
    values: 16,
};

fn table() -> MeasuredTable {
    synth::lambertian(&ALBEDO, RES)
}

#[test]
fn a_tensor_file_round_trips_and_so_does_the_asset() {
    let t = table();
    let file = t.to_tensor_file();
    assert!(file.len() < 100_000, "{} bytes", file.len());
    assert_eq!(MeasuredTable::read(&file).unwrap(), t);
    assert_eq!(MeasuredTable::decode(&t.encode()).unwrap(), t);
}

#[test]
fn corrupt_files_are_refused_naming_what_is_wrong() {
    let file = table().to_tensor_file();
    let err = |b: &[u8]| MeasuredTable::read(b).unwrap_err().to_string();
    assert!(
        err(&file[..10]).contains("truncated"),
        "{}",
        err(&file[..10])
    );
    assert!(err(&file[..file.len() - 1]).contains("ends past"));
    let mut bad = file.clone();
    bad[0] = b'x';
    assert!(err(&bad).contains("not a tensor file"));
    let mut bad = file.clone();
    bad[12] = 2;
    assert!(err(&bad).contains("version 2.0"));
    // Tables with one elevation fewer than the axis claims.
    let mut t = table();
    t.theta_i.push(2.0);
    let e = err(&t.to_tensor_file());
    assert!(e.contains("\"spectra\"") && e.contains("ends past"), "{e}");
    let mut t = table();
    t.luminance.nx = 19;
    t.luminance.values.truncate(19 * 20 * 6);
    let e = err(&t.to_tensor_file());
    assert_eq!(e, "field \"luminance\": 20×19 grid, not square");
    let mut t = table();
    t.vndf
        .values
        .iter_mut()
        .take(32 * 32)
        .for_each(|v| *v = 0.0);
    assert!(err(&t.to_tensor_file()).contains("no mass"));
    let mut t = table();
    t.sigma.values[7] = 0.0;
    assert_eq!(
        err(&t.to_tensor_file()),
        "field \"sigma\": values that are not positive"
    );
    let mut t = table();
    t.theta_i.swap(1, 2);
    assert!(err(&t.to_tensor_file()).contains("increasing"));
    // A missing field: rename one.
    let mut bad = file.clone();
    let at = bad.windows(4).position(|w| w == b"ndf\x02").unwrap();
    bad[at] = b'x';
    assert_eq!(err(&bad), "missing field \"ndf\"");
    // A shape claiming 2^60 values is refused before anything is allocated.
    let mut bad = file;
    let at = bad.windows(7).position(|w| w == b"theta_i").unwrap() + 7 + 2 + 1 + 8;
    bad[at..at + 8].copy_from_slice(&(1u64 << 60).to_le_bytes());
    assert!(err(&bad).contains("ends past"));
}

#[test]
fn the_tabulated_lambertian_reflects_its_albedo() {
    let brdf = MeasuredBrdf::new(&table());
    for theta in [0.1f32, 0.7, 1.2] {
        let wo = dir(theta, 0.3);
        let m = 400;
        let mut sum = Rgb::ZERO;
        for u in grid(m) {
            let wi = dir(u.x.acos(), 2.0 * PI * u.y);
            sum += brdf.f(wo, wi, Lanes::Spectral([450.0, 550.0, 650.0])) * wi.z;
        }
        let albedo = sum * (2.0 * PI / (m * m) as f32);
        let want = Rgb::new(0.3, 0.5, 0.7);
        assert!(albedo.max_element() <= 1.0);
        assert!(
            (albedo - want).abs().max_element() < 0.03 * 0.7,
            "θ {theta}: {albedo}"
        );
        // f itself is close to ρ/π away from grazing angles.
        let f = brdf.f(wo, dir(0.5, 2.0), Lanes::Spectral([550.0; 3])).x;
        assert!((f - 0.5 / PI).abs() < 0.03 * 0.5 / PI, "{f}");
    }
}

#[test]
fn rgb_lanes_read_the_spectra_integrated_to_srgb() {
    let brdf = MeasuredBrdf::new(&table());
    let (wo, wi) = (dir(0.4, 0.0), dir(0.6, 2.5));
    let rgb = brdf.f(wo, wi, Lanes::Rgb) * PI;
    // Linear sRGB of a reflectance rising from 0.2 (blue) to 0.8 (red) under D65.
    assert!(rgb.x > rgb.y && rgb.y > rgb.z, "{rgb}");
    assert!(rgb.x < 0.85 && rgb.z > 0.15, "{rgb}");
    // A flat spectrum is grey: white stays white.
    let flat = synth::lambertian(
        &[(400.0, 0.5), (700.0, 0.5)],
        synth::Resolution {
            theta: 4,
            vndf: 16,
            values: 12,
        },
    );
    let c = MeasuredBrdf::new(&flat).f(wo, wi, Lanes::Rgb) * PI;
    assert!(
        (c - Rgb::splat(c.y)).abs().max_element() < 2e-3 * c.y,
        "{c}"
    );
}

/// A rough conductor of α 0.3 with a flat Fresnel factor of 0.9.
fn ggx_table() -> MeasuredTable {
    synth::ggx(0.3, &[(400.0, 0.9), (700.0, 0.9)], RES)
}

#[test]
fn the_tabulated_ggx_lobe_matches_its_closed_form() {
    let brdf = MeasuredBrdf::new(&ggx_table());
    let alpha2 = 0.09f32;
    let lambda = |z: f32| 0.5 * ((1.0 + alpha2 * (1.0 - z * z) / (z * z)).sqrt() - 1.0);
    let exact = |wo: Vec3A, wi: Vec3A| {
        let wm = (wo + wi).normalize();
        let t = (wm.x * wm.x + wm.y * wm.y) / alpha2 + wm.z * wm.z;
        let d = 1.0 / (PI * alpha2 * t * t);
        0.9 * d / (1.0 + lambda(wo.z) + lambda(wi.z)) / (4.0 * wo.z * wi.z)
    };
    for (wo, wi) in [
        (dir(0.5, 0.0), dir(0.5, PI)),
        (dir(0.3, 1.0), dir(0.6, 1.0 + PI)),
        (dir(1.0, 0.0), dir(0.8, 2.8)),
        (dir(0.2, 0.0), dir(0.5, 1.0)),
    ] {
        let (got, want) = (brdf.f(wo, wi, Lanes::Rgb).y, exact(wo, wi));
        assert!(
            (got - want).abs() < 0.05 * want,
            "{wo} {wi}: {got} vs {want}"
        );
    }
}

#[test]
fn sampling_matches_pdf_and_f() {
    for (t, albedo) in [(table(), 0.5), (ggx_table(), 0.0)] {
        sampling_agrees(&MeasuredBrdf::new(&t), albedo);
    }
}

/// Sampling agrees with f and the pdf, the pdf integrates to 1, and (for `albedo` > 0,
/// the Lambertian) the estimate of the albedo in the middle lane is `albedo`; at most 1
/// otherwise.
fn sampling_agrees(brdf: &MeasuredBrdf, albedo: f64) {
    let lanes = Lanes::Spectral([450.0, 550.0, 650.0]);
    for wo in [dir(0.3, 0.2), dir(1.1, -2.0), -dir(0.6, 1.0)] {
        let (mut by_sampling, mut n) = (0.0f64, 0);
        for u in grid(200) {
            n += 1;
            let Some(s) = brdf.sample(wo, u, lanes) else {
                continue;
            };
            // pdf() finds the normal again from wi, through a square root and arc cosines.
            let pdf = brdf.pdf(wo, s.wi);
            assert!(
                (pdf - s.pdf).abs() <= 5e-3 * s.pdf.max(1.0),
                "pdf {pdf} vs {}",
                s.pdf
            );
            let f = brdf.f(wo, s.wi, lanes);
            assert!((f - s.f).abs().max_element() <= 2e-3 * s.f.max_element().max(1.0));
            by_sampling += (s.f.y * s.wi.z.abs() / s.pdf) as f64;
        }
        let by_sampling = by_sampling / n as f64;
        if albedo > 0.0 {
            assert!((by_sampling - albedo).abs() < 0.03, "{wo}: {by_sampling}");
        } else {
            assert!(
                by_sampling <= 1.0 && by_sampling > 0.5,
                "{wo}: {by_sampling}"
            );
        }
        // The pdf integrates to (nearly) 1 over the hemisphere.
        let m = 400;
        let mut total = 0.0f64;
        for u in grid(m) {
            let wi = dir(u.x.acos(), 2.0 * PI * u.y) * wo.z.signum();
            total += brdf.pdf(wo, wi) as f64;
        }
        let total = total * 2.0 * std::f64::consts::PI / (m * m) as f64;
        assert!((total - 1.0).abs() < 0.04, "{wo}: ∫pdf = {total}");
    }
}

#[test]
fn sampled_directions_follow_the_pdf() {
    // Histogram over (cos θ, φ) cells against ∫ pdf over each cell.
    let brdf = MeasuredBrdf::new(&table());
    let wo = dir(0.8, 0.5);
    let (nc, np) = (8usize, 8usize);
    let mut counts = vec![0f64; nc * np];
    let side = 300;
    for u in grid(side) {
        if let Some(s) = brdf.sample(wo, u, Lanes::Rgb) {
            let c = ((s.wi.z * nc as f32) as usize).min(nc - 1);
            let p = (((s.wi.y.atan2(s.wi.x) / (2.0 * PI) + 0.5) * np as f32) as usize).min(np - 1);
            counts[c * np + p] += 1.0;
        }
    }
    let total = (side * side) as f64;
    let m = 40;
    for c in 0..nc {
        for p in 0..np {
            let mut expected = 0.0f64;
            for u in grid(m) {
                let z = (c as f32 + u.x) / nc as f32;
                let phi = ((p as f32 + u.y) / np as f32 - 0.5) * 2.0 * PI;
                expected += brdf.pdf(wo, dir(z.acos(), phi)) as f64;
            }
            let expected =
                expected / (m * m) as f64 * (2.0 * std::f64::consts::PI) / (nc * np) as f64;
            let got = counts[c * np + p] / total;
            assert!(
                (got - expected).abs() < 0.1 * expected + 5e-4,
                "cell ({c}, {p}): {got} vs {expected}"
            );
        }
    }
}

#[test]
fn the_tabulated_lambertian_is_reciprocal() {
    let brdf = MeasuredBrdf::new(&table());
    for (a, b) in [
        (dir(0.2, 0.1), dir(1.0, 2.0)),
        (dir(0.9, -1.0), dir(0.5, 0.7)),
    ] {
        let (fab, fba) = (brdf.f(a, b, Lanes::Rgb), brdf.f(b, a, Lanes::Rgb));
        assert!(
            (fab - fba).abs().max_element() < 0.03 * fab.max_element(),
            "{fab} {fba}"
        );
    }
}

/// The tables of `tests/data/pbrt_v4/measured_*.bsdf`, which pbrt-v4 rendered: the
/// Lambertian of the tests above, and a rough conductor with a coloured Fresnel factor.
fn reference_tables() -> [(&'static str, MeasuredTable); 2] {
    [
        ("lambert", table()),
        (
            "ggx",
            synth::ggx(0.4, &[(400.0, 0.9), (550.0, 0.6), (700.0, 0.95)], GGX_RES),
        ),
    ]
}

fn reference_path(name: &str) -> String {
    format!(
        "{}/tests/data/pbrt_v4/measured_{name}.bsdf",
        env!("CARGO_MANIFEST_DIR")
    )
}

/// Writes the reference tables: `cargo test -p rayfarm-core --lib write_measured_references
/// -- --ignored`.
#[test]
#[ignore]
fn write_measured_references() {
    for (name, t) in reference_tables() {
        std::fs::write(reference_path(name), t.to_tensor_file()).unwrap();
    }
}

#[test]
fn the_stored_reference_tables_are_the_generators() {
    let close = |a: &[f32], b: &[f32]| {
        let worst = a
            .iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f32::max);
        a.len() == b.len() && worst <= 1e-4
    };
    for (name, made) in reference_tables() {
        let stored = MeasuredTable::read(&std::fs::read(reference_path(name)).unwrap()).unwrap();
        assert!(close(&stored.vndf.values, &made.vndf.values), "{name}");
        assert!(
            close(&stored.spectra.values, &made.spectra.values),
            "{name}"
        );
        assert!(close(&stored.ndf.values, &made.ndf.values), "{name}");
        assert!(close(&stored.sigma.values, &made.sigma.values), "{name}");
        assert_eq!(stored.theta_i, made.theta_i);
        assert_eq!(stored.wavelengths, made.wavelengths);
    }
}
