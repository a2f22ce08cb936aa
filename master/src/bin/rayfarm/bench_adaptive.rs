//! `rayfarm bench adaptive`: adaptive against uniform sampling for the same time, on
//! Bitterli's scenes against Tungsten's references.
//!
//! For each scene and round: an adaptive render to `--target-error` (time `T`, relMSE
//! against the box-downsampled reference); a uniform render at 64 spp to measure the
//! time per spp; then a uniform render at the spp that should take `T`. Since the
//! match is never exact, the uniform relMSE at exactly `T` is read off the log–log line
//! through the two uniform renders, and the round's figure is the adaptive relMSE over
//! it. Images are the same every round (fixed seeds); only the times vary, so rounds
//! measure how far the machine's noise moves the ratio.
//!
//! Prints one JSON line per render, a table and the ratios. Times are the process's CPU seconds
//! (wall seconds are printed too): on a machine shared with other work, wall time
//! measures the neighbours. Besides the image's relMSE, each row gives its worst
//! tile's (the adaptive plan's grid) and the share of tiles whose error against the
//! reference, `Z_95·sqrt(relMSE)`, exceeds the target. Not a test: the figures depend
//! on the machine.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use rayfarm_core::adaptive::Plan;
use rayfarm_core::description::{FilterDesc, FilterKind};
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
    /// Rounds per scene (the ratio's spread is the machine's noise).
    #[arg(long, default_value_t = 1)]
    rounds: u32,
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
    /// CPU seconds of the process (all threads) during the render.
    cpu_s: f64,
    /// Rays traced (the film's count): the render's cost, free of the machine's noise.
    rays: u64,
    rel_mse: f64,
    /// The worst tile's relMSE against the reference.
    worst_tile_rel_mse: f64,
    /// Share of tiles whose `Z_95·sqrt(relMSE)` against the reference exceeds the target.
    tiles_above_target: f64,
    /// The image's own estimate (`core::estimate`) of its relMSE.
    est_rel_mse: f64,
}

pub(crate) fn run(args: Args) -> anyhow::Result<()> {
    let mut rows = Vec::new();
    let mut ratios: Vec<(String, f64, f64)> = Vec::new();
    for name in &args.only {
        let (res, adjust): ((u32, u32), fn(&mut SceneDescription)) = match name.as_str() {
            "cornell-box" => ((256, 256), |_| {}),
            "veach-mis" => ((320, 180), rayfarm_core::reference::tungsten_veach_mis),
            other => anyhow::bail!("--only {other}: expected cornell-box or veach-mis"),
        };
        for _ in 0..args.rounds.max(1) {
            let round = compare_scene(&args, name, res, adjust)?;
            let (time, rays) = (
                equal_cost_ratio(&round, |r| r.cpu_s),
                equal_cost_ratio(&round, |r| r.rays as f64),
            );
            ratios.push((name.clone(), time, rays));
            rows.extend(round);
        }
    }
    println!(
        "\n{:<12} {:<12} {:>9} {:>8} {:>8} {:>11} {:>11} {:>11} {:>8}",
        "scene",
        "mode",
        "mean spp",
        "cpu s",
        "wall s",
        "relMSE",
        "est relMSE",
        "worst tile",
        ">target"
    );
    for r in &rows {
        println!(
            "{:<12} {:<12} {:>9.2} {:>8.2} {:>8.2} {:>11.4e} {:>11.4e} {:>11.4e} {:>7.1}%",
            r.scene,
            r.mode,
            r.spp,
            r.cpu_s,
            r.wall_s,
            r.rel_mse,
            r.est_rel_mse,
            r.worst_tile_rel_mse,
            r.tiles_above_target * 100.0
        );
    }
    println!("\nadaptive relMSE / uniform relMSE at the adaptive render's cost:");
    for name in &args.only {
        let of = |pick: fn(&(String, f64, f64)) -> f64| -> Vec<f64> {
            ratios.iter().filter(|x| &x.0 == name).map(pick).collect()
        };
        println!("{name:<12} at equal CPU time   {}", spread(&of(|x| x.1)));
        println!("{name:<12} at equal rays traced {}", spread(&of(|x| x.2)));
    }
    Ok(())
}

/// "mean M (min, max; rounds …)" of `r`.
fn spread(r: &[f64]) -> String {
    let lo = r.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = r.iter().copied().fold(0.0, f64::max);
    let mean = r.iter().sum::<f64>() / r.len() as f64;
    let each: Vec<String> = r.iter().map(|x| format!("{x:.3}")).collect();
    format!(
        "mean {mean:.3} (min {lo:.3}, max {hi:.3}; rounds {})",
        each.join(" ")
    )
}

/// A round's adaptive relMSE over the uniform one at the adaptive render's `cost` (CPU
/// seconds or rays), on the log–log line through the round's two uniform renders.
fn equal_cost_ratio(round: &[Row], cost: impl Fn(&Row) -> f64) -> f64 {
    let [a, u0, u1] = round else {
        return f64::NAN;
    };
    let slope = (u1.rel_mse / u0.rel_mse).ln() / (cost(u1) / cost(u0)).ln();
    let uniform = u1.rel_mse * (cost(a) / cost(u1)).powf(slope);
    a.rel_mse / uniform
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
            // Against Tungsten's RGB references: RGB transport.
            colour: Some(rayfarm_core::description::ColourMode::Rgb),
            ..Default::default()
        }
        .apply(&mut desc)
        .map_err(anyhow::Error::msg)?;
        Ok(Scene::build(&desc, &parsed.assets)?)
    };
    let tiles = rayfarm_core::adaptive::tile_grid(w, h);
    let row = |mode, film: &Film, (wall_s, cpu_s): (f64, f64)| -> anyhow::Result<Row> {
        let image = RgbImage::from_film(film);
        let c = compare(&image, &reference)?;
        let mut tile_mse = Vec::with_capacity(tiles.len());
        for t in &tiles {
            tile_mse.push(compare(&crop(&image, t), &crop(&reference, t))?.rel_mse);
        }
        let limit = (args.target_error / rayfarm_core::estimate::Z_95).powi(2);
        let r = Row {
            scene: name.to_string(),
            mode,
            width: w,
            height: h,
            spp: film.samples() as f64 / (w as f64 * h as f64),
            wall_s,
            cpu_s,
            rays: film.pixels().iter().map(|p| p.rays).sum(),
            rel_mse: c.rel_mse,
            worst_tile_rel_mse: tile_mse.iter().copied().fold(0.0, f64::max),
            tiles_above_target: tile_mse.iter().filter(|&&m| m > limit).count() as f64
                / tiles.len() as f64,
            est_rel_mse: rayfarm_core::estimate::estimate(film.pixels()).rel_mse,
        };
        println!("{}", serde_json::to_string(&r)?);
        Ok(r)
    };
    let mut rows = Vec::new();

    // Adaptive: the scene's nominal spp is the cap.
    let scene = build(args.max_spp)?;
    let mut plan = Plan::new(w, h, args.target_error, args.max_spp)?;
    let clock = Clock::start();
    let (film, _) = render_adaptive(&scene, &mut plan, args.threads, &|_| {}, &mut |_| {})?;
    let adaptive_t = clock.stop();
    let g = plan.progress();
    eprintln!(
        "{name}: adaptive to {}: {} passes, {}/{} tiles converged, {} capped, {}–{} spp",
        args.target_error, g.pass, g.converged, g.tiles, g.capped, g.spp_min, g.spp_max
    );
    rows.push(row("adaptive", &film, adaptive_t)?);

    // Uniform: calibrate the time per spp, then match the adaptive render's CPU time.
    let (film64, t64) = uniform(&build(64)?, 64, args.threads);
    rows.push(row("uniform", &film64, t64)?);
    let spp = ((64.0 * adaptive_t.1 / t64.1).round() as u32).max(1);
    let (film_eq, t_eq) = uniform(&build(spp)?, spp, args.threads);
    rows.push(row("uniform", &film_eq, t_eq)?);
    Ok(rows)
}

/// A uniform render at `spp` on 16-pixel tiles; the film and its (wall, CPU) seconds.
fn uniform(scene: &Scene, spp: u32, threads: usize) -> (Film, (f64, f64)) {
    let (w, h) = scene.resolution();
    let buckets: Vec<Bucket> = Bucket::tiled(w, h, 16, SampleRange::all(spp));
    let clock = Clock::start();
    let film = render_film(scene, &buckets, threads, &|_| {});
    (film, clock.stop())
}

/// Wall and process CPU time since `start`.
struct Clock {
    wall: Instant,
    cpu: f64,
}

impl Clock {
    fn start() -> Self {
        Self {
            wall: Instant::now(),
            cpu: rayfarm_core::cputime::process_cpu_s().unwrap_or(0.0),
        }
    }

    /// (wall, CPU) seconds.
    fn stop(&self) -> (f64, f64) {
        (
            self.wall.elapsed().as_secs_f64(),
            rayfarm_core::cputime::process_cpu_s().unwrap_or(0.0) - self.cpu,
        )
    }
}

/// The pixels of `r` from `image`.
fn crop(image: &RgbImage, r: &Rect) -> RgbImage {
    let data = (r.y0..r.y1)
        .flat_map(|y| {
            let row = (y * image.width) as usize;
            image.data[row + r.x0 as usize..row + r.x1 as usize]
                .iter()
                .copied()
        })
        .collect();
    RgbImage {
        width: r.width(),
        height: r.height(),
        data,
    }
}

fn reference(dir: &Path, w: u32, h: u32) -> anyhow::Result<RgbImage> {
    let path = dir.join("TungstenRender.exr");
    let full = read_exr_rgb(&path).with_context(|| format!("reading {}", path.display()))?;
    Ok(downsample_to(&full, w, h)?)
}
