//! Photon mapping on `water-caustic` (Bitterli's water surface in a Cornell box under a
//! 5 mm light), against Tungsten's reference: the caustic on the floor under the water
//! is where path tracing fails and photon mapping must not.
//!
//! Skips (passing, with a note) when `../shared` is absent. Set `RAYFARM_PHOTON_PNG=DIR`
//! to write the images compared (sRGB PNGs) into `DIR`.

use std::path::PathBuf;
use std::time::Instant;

use rayfarm_core::description::{CausticDesc, FilterDesc, FilterKind, IntegratorKind, PhotonDesc};
use rayfarm_core::image::{RgbImage, read_exr_rgb, write_png_rgb8};
use rayfarm_core::metrics::compare;
use rayfarm_core::parse::Parsed;
use rayfarm_core::render::{Overrides, render_film};
use rayfarm_core::{Bucket, SampleRange, Scene};

const W: u32 = 128;
const H: u32 = 128;
const THREADS: usize = 2;

fn load() -> Option<(Parsed, RgbImage)> {
    let dir = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/scenes/bitterli/water-caustic"
    ));
    if !dir.join("scene-v4.pbrt").exists() {
        eprintln!("note: {} is absent (no ../shared); skipping", dir.display());
        return None;
    }
    let mut parsed = rayfarm_core::parse::load(&dir.join("scene-v4.pbrt")).expect("scene loads");
    // Box-filtered pixels compare with the box-downsampled reference (as core/tests/bitterli.rs).
    parsed.description.filter = FilterDesc {
        kind: FilterKind::Box,
        radius: [0.5, 0.5],
    };
    let reference = read_exr_rgb(&dir.join("TungstenRender.exr"))
        .expect("reference reads")
        .box_downsample(W, H)
        .expect("reference downsamples");
    Some((parsed, reference))
}

/// Renders with `integrator` at `spp`; (image, wall seconds of the render, build excluded).
fn render(
    parsed: &Parsed,
    integrator: &str,
    spp: u32,
    photons: Option<PhotonDesc>,
) -> (RgbImage, f64) {
    let mut desc = parsed.description.clone();
    Overrides {
        spp: Some(spp),
        resolution: Some((W, H)),
        integrator: Some(integrator.into()),
        ..Default::default()
    }
    .apply(&mut desc)
    .unwrap();
    match (photons, &mut desc.integrator.kind) {
        (Some(p), IntegratorKind::Sppm(d) | IntegratorKind::PhotonMap(d)) => *d = p,
        (Some(p), IntegratorKind::CausticPath(c)) => {
            *c = CausticDesc {
                radius: Some(p.radius),
                photons_per_pass: p.photons_per_pass,
            }
        }
        _ => {}
    }
    let scene = Scene::build(&desc, &parsed.assets).expect("scene builds");
    let buckets = Bucket::tiled(W, H, 16, SampleRange::all(spp));
    // The render alone: the scene build (the water's BVH) is the same for both.
    let t = Instant::now();
    let film = render_film(&scene, &buckets, THREADS, &|_| {});
    let secs = t.elapsed().as_secs_f64();
    assert_eq!(film.bad_samples(), 0, "{integrator}: NaN/inf samples");
    (RgbImage::from_film(&film), secs)
}

fn save(name: &str, img: &RgbImage) {
    let Some(dir) = std::env::var_os("RAYFARM_PHOTON_PNG") else {
        return;
    };
    let bytes: Vec<u8> = img
        .data
        .iter()
        .flat_map(|p| p.map(|v| (v.clamp(0.0, 1.0).powf(1.0 / 2.2) * 255.0).round() as u8))
        .collect();
    let k = 4usize;
    let w = img.width as usize;
    let mut big = Vec::new();
    for y in 0..img.height as usize * k {
        for x in 0..w * k {
            let i = 3 * ((y / k) * w + x / k);
            big.extend_from_slice(&bytes[i..i + 3]);
        }
    }
    write_png_rgb8(
        &PathBuf::from(dir).join(name),
        img.width * 4,
        img.height * 4,
        &big,
    )
    .unwrap();
}

/// Mean luminance of `img` over the rectangle, and its pixels' luminances.
fn region(img: &RgbImage, (x0, x1, y0, y1): (u32, u32, u32, u32)) -> (f64, Vec<f64>) {
    let mut v = Vec::new();
    for y in y0..y1 {
        for x in x0..x1 {
            let p = img.data[(y * img.width + x) as usize];
            v.push((0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2]) as f64);
        }
    }
    (v.iter().sum::<f64>() / v.len() as f64, v)
}

/// Pearson correlation of two equally long lists.
fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt()
}

/// Under the water, at 128×128: the back wall with its caustic network, and the floor.
const BACK_WALL: (u32, u32, u32, u32) = (30, 98, 60, 90);
const FLOOR: (u32, u32, u32, u32) = (20, 108, 100, 124);

#[test]
fn sppm_lights_the_water_as_the_reference_does_and_beats_path_tracing_at_equal_time() {
    let Some((parsed, reference)) = load() else {
        return;
    };
    save("reference.png", &reference);
    // The scene's radius (0.01) is sized for its 1024² film; at 128² a pixel is 8× wider,
    // and so is the radius that gathers as many photons per pixel.
    let photons = PhotonDesc {
        radius: 0.08,
        photons_per_pass: None,
    };
    let passes = 16;
    let (sppm, t_sppm) = render(&parsed, "sppm", passes, Some(photons));
    save("sppm.png", &sppm);
    // Path tracing given the same wall time (its spp scaled from a 4-spp render).
    let (_, t4) = render(&parsed, "path", 4, None);
    let spp = ((4.0 * t_sppm / t4).round() as u32).clamp(4, 1024);
    let (path, t_path) = render(&parsed, "path", spp, None);
    save("path.png", &path);
    let cs = compare(&sppm, &reference).unwrap();
    let cp = compare(&path, &reference).unwrap();
    eprintln!(
        "water-caustic {W}x{H}: sppm {passes} passes of {} photons in {t_sppm:.2} s: relMSE {:.4e}; \
         path {spp} spp in {t_path:.2} s: relMSE {:.4e} ({:.1}x sppm's)",
        W * H,
        cs.rel_mse,
        cp.rel_mse,
        cp.rel_mse / cs.rel_mse
    );
    for (name, rect, min_corr) in [("back wall", BACK_WALL, 0.6), ("floor", FLOOR, 0.9)] {
        let (mr, vr) = region(&reference, rect);
        let (ms, vs) = region(&sppm, rect);
        let (mp, vp) = region(&path, rect);
        let (ks, kp) = (correlation(&vr, &vs), correlation(&vr, &vp));
        eprintln!(
            "  {name} under water: mean luminance reference {mr:.4}, sppm {ms:.4}, path {mp:.4}; \
             correlation with the reference sppm {ks:.3}, path {kp:.3}"
        );
        // Measured: back wall 0.1451 / 0.1500 (+3%), correlation 0.77; floor 0.1527 /
        // 0.1599 (+5%), 0.96. Path tracing: 3–4% of the reference's light.
        assert!((ms / mr - 1.0).abs() < 0.15, "{name}: sppm {ms} vs {mr}");
        assert!(ks > min_corr, "{name}: the pattern differs ({ks})");
        assert!(
            mp < 0.5 * mr,
            "{name}: path tracing found the caustic? {mp} vs {mr}"
        );
    }
    // Jensen's final gather with the photons of all 16 passes in one map.
    let jensen = PhotonDesc {
        radius: 0.05,
        photons_per_pass: Some(16 * W * H),
    };
    let (pm, t_pm) = render(&parsed, "photonmap", passes, Some(jensen));
    save("photonmap.png", &pm);
    let cj = compare(&pm, &reference).unwrap();
    let (mr, _) = region(&reference, FLOOR);
    let (mj, _) = region(&pm, FLOOR);
    eprintln!(
        "  photonmap: {passes} spp, one pass of {} photons in {t_pm:.2} s: relMSE {:.4e}; \
         floor {mj:.4} (reference {mr:.4})",
        16 * W * H,
        cj.rel_mse
    );
    // Measured 2.48e-2 in 12.3 s (not equal time: the gather ray doubles the camera
    // paths); still far below path tracing's.
    assert!(cj.rel_mse * 5.0 < cp.rel_mse, "photonmap {}", cj.rel_mse);
    // Measured 1.49e-2 against 0.376 at 16 spp (path tracing barely improves with time here).
    assert!(
        cs.rel_mse * 5.0 < cp.rel_mse,
        "sppm {} vs path {}",
        cs.rel_mse,
        cp.rel_mse
    );
    // Path tracing with the caustics from photons: the same passes and photons as sppm.
    let (cpath, t_c) = render(&parsed, "causticpath", passes, Some(photons));
    save("causticpath.png", &cpath);
    let cc = compare(&cpath, &reference).unwrap();
    eprintln!(
        "  causticpath: {passes} spp with {} caustic photon paths a pass in {t_c:.2} s: relMSE {:.4e}",
        W * H,
        cc.rel_mse
    );
    for (name, rect) in [("back wall", BACK_WALL), ("floor", FLOOR)] {
        let (mr, vr) = region(&reference, rect);
        let (mc, vc) = region(&cpath, rect);
        let k = correlation(&vr, &vc);
        eprintln!("    {name}: mean luminance {mc:.4} (reference {mr:.4}), correlation {k:.3}");
        // Measured: back wall 0.1501 (+3%), correlation 0.60; floor 0.1604 (+5%), 0.92.
        assert!(
            (mc / mr - 1.0).abs() < 0.15,
            "{name}: causticpath {mc} vs {mr}"
        );
    }
    // Measured 3.55e-2 in 2.7 s (sppm's 1.49e-2 in 1.7 s: here nearly all light is caustic,
    // and the path-traced rest is noisier than sppm's one density estimate).
    assert!(
        cc.rel_mse * 5.0 < cp.rel_mse,
        "causticpath {} vs path {}",
        cc.rel_mse,
        cp.rel_mse
    );
}

/// Figures (run with `--nocapture`): photons per second per core, bytes per photon on the
/// wire, map size, and the photon pass's time against the gather pass's, on one thread.
#[test]
fn water_caustic_photon_figures() {
    use rayfarm_core::photon::record::{PHOTON_BYTES, encode_photons};
    use rayfarm_core::photon::{PassMaps, shoot_pass};
    use rayfarm_core::render::render_bucket_photons;
    let Some((parsed, _)) = load() else {
        return;
    };
    let mut desc = parsed.description.clone();
    Overrides {
        spp: Some(1),
        resolution: Some((W, H)),
        ..Default::default()
    }
    .apply(&mut desc)
    .unwrap();
    let scene = Scene::build(&desc, &parsed.assets).expect("scene builds");
    let setup = scene.photon_setup().expect("the scene asks for sppm");
    let n = setup.photons_per_pass;
    let t = Instant::now();
    let (photons, stats) = shoot_pass(&scene, 0, n, 1);
    let shoot_s = t.elapsed().as_secs_f64();
    let bytes = encode_photons(0, &photons);
    let maps = PassMaps::build(&setup, 0, &photons);
    let t = Instant::now();
    let bucket = Bucket {
        rect: rayfarm_core::Rect::full(W, H),
        samples: SampleRange::all(1),
    };
    render_bucket_photons(&scene, &bucket, &maps).unwrap();
    let gather_s = t.elapsed().as_secs_f64();
    eprintln!(
        "water-caustic {W}x{H}, one pass of {n} photon paths on one thread:\n  \
         photons: {:.0} paths/s/core ({} stored, {:.2} per path, {} rays)\n  \
         wire: {PHOTON_BYTES} bytes per stored photon, {:.1} per path shot; map asset {} bytes\n  \
         map in memory: {} bytes ({} photons, direct ones left to light sampling)\n  \
         photon pass {:.3} s, gather pass {:.3} s ({:.1}% of the pass in photons)",
        n as f64 / shoot_s,
        stats.stored,
        stats.stored as f64 / n as f64,
        stats.rays,
        bytes.len() as f64 / n as f64,
        bytes.len(),
        maps.global.memory_bytes(),
        maps.len(),
        shoot_s,
        gather_s,
        100.0 * shoot_s / (shoot_s + gather_s)
    );
    assert_eq!(stats.emitted, n as u64);
    assert_eq!(stats.stored, photons.len() as u64);
    assert_eq!(bytes.len(), 17 + PHOTON_BYTES * photons.len());
    assert!(!maps.is_empty() && maps.len() <= photons.len());
}

/// Progressive photon mapping is consistent: at 64×64, the error against the reference
/// falls as passes are added (the radius shrinking as it does). Measured: 3.70e-2 at 4
/// passes, 1.89e-2 at 16, 1.28e-2 at 64.
#[test]
fn sppm_error_falls_with_passes() {
    let Some((parsed, _)) = load() else {
        return;
    };
    let dir = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/scenes/bitterli/water-caustic"
    ));
    let reference = read_exr_rgb(&dir.join("TungstenRender.exr"))
        .unwrap()
        .box_downsample(64, 64)
        .unwrap();
    let photons = PhotonDesc {
        radius: 0.16,
        photons_per_pass: None,
    };
    let mut last = f64::INFINITY;
    for passes in [4, 16, 64] {
        let mut desc = parsed.description.clone();
        Overrides {
            spp: Some(passes),
            resolution: Some((64, 64)),
            integrator: Some("sppm".into()),
            ..Default::default()
        }
        .apply(&mut desc)
        .unwrap();
        desc.integrator.kind = IntegratorKind::Sppm(photons);
        let scene = Scene::build(&desc, &parsed.assets).unwrap();
        let film = render_film(
            &scene,
            &Bucket::tiled(64, 64, 16, SampleRange::all(passes)),
            THREADS,
            &|_| {},
        );
        let c = compare(&RgbImage::from_film(&film), &reference).unwrap();
        eprintln!(
            "water-caustic 64x64 sppm {passes:>2} passes: relMSE {:.4e}",
            c.rel_mse
        );
        assert!(
            c.rel_mse < last,
            "{passes} passes: {} after {last}",
            c.rel_mse
        );
        last = c.rel_mse;
    }
}
