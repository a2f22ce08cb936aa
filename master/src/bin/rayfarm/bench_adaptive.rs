//! `rayfarm bench adaptive`: adaptive against uniform sampling for the same wall time,
//! on Bitterli's scenes against Tungsten's references.
//!
//! For each scene: an adaptive render to `--target-error` (wall time `T`, relMSE
//! against the box-downsampled reference); a uniform render at 16 spp to measure the
//! time per spp; then a uniform render at the spp that takes `T`. Prints one JSON line
//! per render and a table. Not a test: the figures depend on the machine and its load.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use rayfarm_core::adaptive::Plan;
use rayfarm_core::description::{
    ConductorSpec, FilterDesc, FilterKind, MaterialDesc, MicrofacetKind, Rgb,
};
use rayfarm_core::image::{RgbImage, read_exr_rgb};
use rayfarm_core::metrics::{compare, downsample_to};
use rayfarm_core::render::{Overrides, render_adaptive, render_film};
use rayfarm_core::{Bucket, Film, Rect, SampleRange, Scene, SceneDescription};

/// Arguments of `rayfarm bench adaptive`.
#[derive(clap::Args)]
pub(crate) struct Args {
    /// Directory holding `cornell-box/` and `veach-mis/` (scene-v4.pbrt and
    /// TungstenRender.exr each).
    #[arg(long, default_value = "../shared/scenes/bitterli")]
    scenes: PathBuf,
    /// Target relative error at 95% confidence.
    #[arg(long, default_value_t = 0.1)]
    target_error: f64,
    /// Cap on samples per pixel.
    #[arg(long, default_value_t = 1024)]
    max_spp: u32,
    /// Render threads.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Scenes to run (cornell-box, veach-mis).
    #[arg(long, value_delimiter = ',', default_value = "cornell-box,veach-mis")]
    only: Vec<String>,
}

/// One render's figures.
#[derive(serde::Serialize)]
struct Row {
    scene: String,
    mode: &'static str,
    width: u32,
    height: u32,
    /// Mean samples per pixel.
    spp: f64,
    wall_s: f64,
    rel_mse: f64,
    /// The image's own estimate (`core::estimate`) of its relMSE.
    est_rel_mse: f64,
}

pub(crate) fn run(args: Args) -> anyhow::Result<()> {
    let mut rows = Vec::new();
    for name in &args.only {
        let (res, adjust): ((u32, u32), fn(&mut SceneDescription)) = match name.as_str() {
            "cornell-box" => ((256, 256), |_| {}),
            "veach-mis" => ((320, 180), tungsten_veach_mis),
            other => anyhow::bail!("--only {other}: expected cornell-box or veach-mis"),
        };
        rows.extend(compare_scene(&args, name, res, adjust)?);
    }
    println!(
        "\n{:<12} {:<10} {:>9} {:>9} {:>11} {:>11}",
        "scene", "mode", "mean spp", "wall s", "relMSE", "est relMSE"
    );
    for r in &rows {
        println!(
            "{:<12} {:<10} {:>9.2} {:>9.2} {:>11.4e} {:>11.4e}",
            r.scene, r.mode, r.spp, r.wall_s, r.rel_mse, r.est_rel_mse
        );
    }
    Ok(())
}

fn compare_scene(
    args: &Args,
    name: &str,
    (w, h): (u32, u32),
    adjust: fn(&mut SceneDescription),
) -> anyhow::Result<Vec<Row>> {
    let dir = args.scenes.join(name);
    let mut parsed = rayfarm_core::parse::load(&dir.join("scene-v4.pbrt"))?;
    adjust(&mut parsed.description);
    // As core/tests/bitterli.rs: a half-pixel box filter makes a pixel the mean over its
    // area, which is what box-downsampling the reference computes.
    parsed.description.filter = FilterDesc {
        kind: FilterKind::Box,
        radius: [0.5, 0.5],
    };
    let reference = reference(&dir, w, h)?;
    let build = |spp: u32| -> anyhow::Result<Scene> {
        let mut desc = parsed.description.clone();
        Overrides {
            spp: Some(spp),
            resolution: Some((w, h)),
            ..Default::default()
        }
        .apply(&mut desc)
        .map_err(anyhow::Error::msg)?;
        Ok(Scene::build(&desc, &parsed.assets)?)
    };
    let row = |mode, film: &Film, wall_s: f64| -> anyhow::Result<Row> {
        let c = compare(&RgbImage::from_film(film), &reference)?;
        let r = Row {
            scene: name.to_string(),
            mode,
            width: w,
            height: h,
            spp: film.samples() as f64 / (w as f64 * h as f64),
            wall_s,
            rel_mse: c.rel_mse,
            est_rel_mse: rayfarm_core::estimate::estimate(film.pixels()).rel_mse,
        };
        println!("{}", serde_json::to_string(&r)?);
        Ok(r)
    };
    let mut rows = Vec::new();

    // Adaptive: the scene's nominal spp is the cap.
    let scene = build(args.max_spp)?;
    let mut plan = Plan::new(w, h, args.target_error, args.max_spp)?;
    let t = Instant::now();
    let (film, _) = render_adaptive(&scene, &mut plan, args.threads, &|_| {}, &mut |_| {})?;
    let adaptive_s = t.elapsed().as_secs_f64();
    let g = plan.progress();
    eprintln!(
        "{name}: adaptive to {}: {} passes, {}/{} tiles converged, {} capped, {}–{} spp",
        args.target_error, g.pass, g.converged, g.tiles, g.capped, g.spp_min, g.spp_max
    );
    rows.push(row("adaptive", &film, adaptive_s)?);

    // Uniform: calibrate the time per spp, then match the adaptive render's wall time.
    let (film16, t16) = uniform(&build(16)?, 16, args.threads);
    rows.push(row("uniform", &film16, t16)?);
    let spp = ((16.0 * adaptive_s / t16).round() as u32).max(1);
    let (film_eq, t_eq) = uniform(&build(spp)?, spp, args.threads);
    rows.push(row("uniform", &film_eq, t_eq)?);
    // The same samples drawn from the adaptive job's sampler (nominal spp = the cap):
    // what the padding alone costs, apart from where the samples go.
    let (film_nom, t_nom) = uniform(&scene, spp, args.threads);
    rows.push(row("uniform@cap", &film_nom, t_nom)?);
    Ok(rows)
}

/// A uniform render at `spp` on 16-pixel tiles; the film and its wall time.
fn uniform(scene: &Scene, spp: u32, threads: usize) -> (Film, f64) {
    let (w, h) = scene.resolution();
    let buckets: Vec<Bucket> = Rect::full(w, h)
        .tiles(16)
        .into_iter()
        .map(|rect| Bucket {
            rect,
            samples: SampleRange::all(spp),
        })
        .collect();
    let t = Instant::now();
    let film = render_film(scene, &buckets, threads, &|_| {});
    (film, t.elapsed().as_secs_f64())
}

fn reference(dir: &Path, w: u32, h: u32) -> anyhow::Result<RgbImage> {
    let path = dir.join("TungstenRender.exr");
    let full = read_exr_rgb(&path).with_context(|| format!("reading {}", path.display()))?;
    Ok(downsample_to(&full, w, h)?)
}

/// What Tungsten rendered for veach-mis where the pbrt-v4 conversion departs from it:
/// direct light only, Beckmann plates, Fresnel scaled by the plates' albedo 0.3. The
/// same adjustment as `core/tests/bitterli.rs`'s (which says how each was found).
fn tungsten_veach_mis(desc: &mut SceneDescription) {
    desc.integrator.max_depth = 1;
    for m in &mut desc.materials {
        if let MaterialDesc::Conductor { spec, roughness } = m {
            roughness.distribution = MicrofacetKind::Beckmann;
            if let ConductorSpec::EtaK { eta, k } = *spec {
                *spec = ConductorSpec::ScaledEtaK {
                    eta,
                    k,
                    scale: Rgb::splat(0.3),
                };
            }
        }
    }
}
