//! `rayfarm render`: parse, build and render a scene locally on all cores, with a
//! progress bar; write EXR + PNG and print throughput figures and the image's
//! estimated error (also written into the EXR).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use rayfarm_core::description::ColourMode;
use rayfarm_core::image::{ExrMeta, ExrWindow, write_exr, write_png};
use rayfarm_core::render::{Overrides, default_threads, render_film_with_stats};
use rayfarm_core::{SampleRange, Scene};

/// Tile edge for local rendering: small enough for an even spread over threads and a
/// smooth progress bar, large enough that per-tile overhead vanishes.
const LOCAL_TILE: u32 = 32;

/// Arguments of `rayfarm render`.
#[derive(clap::Args)]
pub(crate) struct Args {
    /// Scene file (.pbrt, or .obj for a model with its MTL materials).
    scene: PathBuf,
    /// Output EXR (a PNG preview is written beside it). Default: the scene's name in the current directory.
    #[arg(short, long)]
    output: Option<PathBuf>,
    #[command(flatten)]
    settings: RenderSettings,
    /// Render threads (default: every core).
    #[arg(long)]
    threads: Option<usize>,
    #[command(flatten)]
    adaptive: AdaptiveArgs,
}

/// `--target-error` and `--max-spp`, shared by `render` and `submit`.
#[derive(clap::Args, Clone, Debug, Default)]
pub(crate) struct AdaptiveArgs {
    /// Sample adaptively: 16 spp per tile, then passes ending on 24, 32, 48, 64, … spp,
    /// a tile stopping once its estimated relative error at 95% confidence is at most
    /// this (e.g. 0.05); the noisiest tenth of the tiles stop at it, quieter ones lower.
    #[arg(long, conflicts_with = "spp")]
    pub(crate) target_error: Option<f64>,
    /// With --target-error: the most samples per pixel any tile gets (default 4096).
    #[arg(long, requires = "target_error")]
    pub(crate) max_spp: Option<u32>,
}

/// Flags that override the scene file, shared by every command that renders.
#[derive(clap::Args, Clone, Debug, Default)]
pub(crate) struct RenderSettings {
    /// Samples per pixel.
    #[arg(long)]
    pub(crate) spp: Option<u32>,
    /// Film size, e.g. 256x256 (the framing is kept).
    #[arg(long, value_parser = crate::remote::parse_resolution)]
    pub(crate) resolution: Option<(u32, u32)>,
    /// Maximum path depth (pbrt's maxdepth).
    #[arg(long)]
    pub(crate) max_depth: Option<u32>,
    /// Sampler seed.
    #[arg(long)]
    pub(crate) seed: Option<u64>,
    /// Integrator: path, sppm (progressive photon mapping), photonmap (photon mapping
    /// with final gather) or causticpath (path tracing with caustics from progressive
    /// photon maps); other pbrt names map to path with a warning.
    #[arg(long)]
    pub(crate) integrator: Option<String>,
    /// How paths carry colour: spectral (as pbrt-v4 renders, the default for pbrt-v4
    /// files) or rgb (faster; what Tungsten's and Mitsuba's RGB references show).
    #[arg(long, value_parser = crate::remote::parse_colour)]
    pub(crate) colour: Option<ColourMode>,
}

impl RenderSettings {
    pub(crate) fn overrides(&self) -> Overrides {
        Overrides {
            spp: self.spp,
            resolution: self.resolution,
            max_depth: self.max_depth,
            seed: self.seed,
            integrator: self.integrator.clone(),
            colour: self.colour,
        }
    }
}

/// Parses `path`, applies `settings`, and builds the scene; logs warnings. Returns the
/// scene with the seconds spent parsing and building.
pub(crate) fn load_scene(
    path: &Path,
    settings: &RenderSettings,
) -> anyhow::Result<(Scene, f64, f64)> {
    let t0 = Instant::now();
    let mut parsed = rayfarm_core::parse::load(path)?;
    for w in &parsed.warnings {
        tracing::warn!("{w}");
    }
    for w in settings
        .overrides()
        .apply(&mut parsed.description)
        .map_err(anyhow::Error::msg)?
    {
        tracing::warn!("{w}");
    }
    let parse_s = t0.elapsed().as_secs_f64();
    let scene = Scene::build(&parsed.description, &parsed.assets)
        .with_context(|| format!("building {}", path.display()))?;
    for w in &scene.warnings {
        tracing::warn!("{w}");
    }
    Ok((scene, parse_s, t0.elapsed().as_secs_f64() - parse_s))
}

/// The whole image at every sample, cut into [`LOCAL_TILE`] tiles.
pub(crate) fn local_buckets(scene: &Scene) -> Vec<rayfarm_core::Bucket> {
    let (width, height) = scene.resolution();
    rayfarm_core::Bucket::tiled(width, height, LOCAL_TILE, SampleRange::all(scene.spp()))
}

pub(crate) fn run(args: Args) -> anyhow::Result<()> {
    let target_error = args.adaptive.target_error;
    let mut settings = args.settings.clone();
    if target_error.is_some() {
        // The cap is the sampler's nominal count (--spp and --target-error exclude
        // each other).
        settings.spp = Some(
            args.adaptive
                .max_spp
                .unwrap_or(rayfarm_core::adaptive::DEFAULT_MAX_SPP),
        );
    }
    let (scene, parse_s, build_s) = load_scene(&args.scene, &settings)?;
    let (width, height) = scene.resolution();
    let spp = scene.spp();
    let threads = args.threads.unwrap_or_else(default_threads);
    let buckets = local_buckets(&scene);
    let mut plan = target_error
        .map(|e| rayfarm_core::adaptive::Plan::new(width, height, e, spp))
        .transpose()
        .map_err(|e| anyhow::anyhow!("--target-error/--max-spp: {e}"))?;
    let total = match &plan {
        Some(_) => 0,
        None => width as u64 * height as u64 * spp as u64,
    };
    let bar = ProgressBar::new(total).with_style(
        ProgressStyle::with_template(
            "{bar:40} {percent:>3}% {human_pos}/{human_len} samples, {per_sec}, eta {eta} {msg}",
        )
        .expect("valid template"),
    );
    let spp_words = match target_error {
        Some(e) => format!("target error {e} (at most {spp} spp)"),
        None => format!("{spp} spp"),
    };
    eprintln!(
        "rendering {} at {width}x{height}, {spp_words}, {} triangles, {} lights, {threads} threads",
        args.scene.display(),
        scene.triangle_count(),
        scene.light_count()
    );
    let t_render = Instant::now();
    let progress = |b: &rayfarm_core::PixelBlock| bar.inc(b.bucket.sample_count());
    let (film, stats) = match &mut plan {
        Some(plan) => {
            rayfarm_core::render::render_adaptive(&scene, plan, threads, &progress, &mut |p| {
                bar.set_length(p.samples_planned());
                let g = p.progress();
                bar.set_message(format!("pass {}, {}–{} spp", g.pass, g.spp_min, g.spp_max));
            })?
        }
        None => render_film_with_stats(&scene, &buckets, threads, &progress),
    };
    let render_s = t_render.elapsed().as_secs_f64();
    bar.finish_and_clear();

    let out = args.output.unwrap_or_else(|| default_output(&args.scene));
    let estimated = rayfarm_core::adaptive::image_estimate(&film, plan.as_ref());
    let mut meta = ExrMeta {
        attributes: vec![
            ("rayfarm.scene".into(), args.scene.display().to_string()),
            ("rayfarm.spp".into(), spp.to_string()),
            ("rayfarm.render_seconds".into(), format!("{render_s:.3}")),
        ],
        // A cropped film's part, inside its frame, as pbrt-v4 writes it.
        window: ExrWindow::of_crop(scene.crop()),
    };
    meta.push_estimate(&estimated);
    if let Some(p) = &plan {
        let g = p.progress();
        eprintln!(
            "adaptive: {} passes, {} of {} tiles converged ({} capped at {spp} spp), {}–{} spp, {:.2} spp on average",
            g.pass,
            g.converged,
            g.tiles,
            g.capped,
            g.spp_min,
            g.spp_max,
            p.samples_planned() as f64 / (width as f64 * height as f64)
        );
        meta.attributes.extend(adaptive_attributes(&g));
    }
    write_exr(&out, &film, &meta)?;
    let png = out.with_extension("png");
    write_png(&png, &film)?;
    let secs = render_s.max(1e-9);
    println!(
        "wrote {} and {}\n{:.3} s render ({parse_s:.3} s parse, {build_s:.3} s build), {:.3} M samples/s, {:.3} M rays/s ({} rays, {} shadow), {} bad samples, {} fireflies",
        out.display(),
        png.display(),
        render_s,
        stats.samples as f64 / secs / 1e6,
        (stats.rays + stats.shadow_rays) as f64 / secs / 1e6,
        stats.rays,
        stats.shadow_rays,
        film.bad_samples(),
        stats.fireflies
    );
    println!(
        "estimated error: {}",
        crate::remote::describe_estimate(&estimated)
    );
    Ok(())
}

/// EXR header attributes of an adaptive render.
pub(crate) fn adaptive_attributes(g: &rayfarm_core::adaptive::Progress) -> Vec<(String, String)> {
    vec![
        ("rayfarm.target_error".into(), g.target_error.to_string()),
        ("rayfarm.max_spp".into(), g.max_spp.to_string()),
        ("rayfarm.passes".into(), g.pass.to_string()),
        (
            "rayfarm.tiles_converged".into(),
            format!("{}/{}", g.converged, g.tiles),
        ),
    ]
}

fn default_output(scene: &Path) -> PathBuf {
    let stem = scene
        .file_stem()
        .map_or_else(|| "render".into(), |s| s.to_string_lossy().into_owned());
    PathBuf::from(format!("{stem}.exr"))
}
