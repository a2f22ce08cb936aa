//! `rayfarm bench error`: a scene's error against a reference at several sample counts,
//! locally or on the farm, beside the error the image estimates of itself.
//!
//! Owns the measurement loop, its table, `error.csv` and `error.svg`. Metrics come from
//! [`rayfarm_core::metrics`] (bench/metrics.py's definitions), the estimate from
//! [`rayfarm_core::estimate`]; on the farm a job goes through exactly what `rayfarm
//! submit --wait -o` does ([`crate::remote::submit_job`], [`crate::remote::wait_and_fetch`]).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use rayfarm_core::estimate::{ErrorEstimate, estimate};
use rayfarm_core::image::{ExrMeta, RgbImage, read_exr_rgb, write_exr};
use rayfarm_core::metrics::{Comparison, compare, downsample_to};
use rayfarm_core::render::{default_threads, render_film_with_stats};
use rayfarm_master::client::Client;
use rayfarm_master::sim::svg::{Line, LineChart, PALETTE, Pt};
use rayfarm_protocol::Split;

use crate::render::{RenderSettings, load_scene, local_buckets};
use rayfarm_core::description::ColourMode;

/// Arguments of `rayfarm bench error`.
#[derive(clap::Args)]
pub(crate) struct Args {
    /// Scene file (.pbrt).
    scene: PathBuf,
    /// Converged image to measure against (EXR); box-downsampled when it is a whole
    /// multiple of the render's size.
    #[arg(long)]
    reference: PathBuf,
    /// Sample counts to render at, ascending.
    #[arg(long, value_delimiter = ',', default_value = "1,4,16,64,256")]
    spp: Vec<u32>,
    /// Film size, e.g. 128x128 (default: the scene's).
    #[arg(long, value_parser = crate::remote::parse_resolution)]
    resolution: Option<(u32, u32)>,
    /// Render on the farm of this master instead of locally.
    #[arg(long)]
    master: Option<String>,
    /// The master's client key, with `--master` (see `rayfarm submit --help`).
    #[arg(long, env = "RAYFARM_KEY_FILE", value_name = "PATH")]
    key_file: Option<PathBuf>,
    /// Local render threads (default: every core).
    #[arg(long)]
    threads: Option<usize>,
    /// Where `error.csv`, `error.svg` and the renders (`spp<N>.exr`) go.
    #[arg(short = 'o', long, default_value = "bench-error")]
    output: PathBuf,
}

/// One sample count's figures.
#[derive(Clone, Debug)]
pub(crate) struct Row {
    /// Samples per pixel.
    pub(crate) spp: u32,
    /// Seconds: the render phase locally; submission to the last merge on the farm.
    pub(crate) wall_s: f64,
    /// Camera samples per wall second.
    pub(crate) samples_per_s: f64,
    /// Measured against the reference.
    pub(crate) measured: Comparison,
    /// Estimated from the image's own variance.
    pub(crate) estimated: ErrorEstimate,
}

pub(crate) fn run(args: Args) -> anyhow::Result<()> {
    let reference = read_exr_rgb(&args.reference)?;
    std::fs::create_dir_all(&args.output)
        .with_context(|| format!("creating {}", args.output.display()))?;
    let mut spps = args.spp.clone();
    spps.sort_unstable();
    spps.dedup();
    if spps.first() == Some(&0) {
        anyhow::bail!("--spp: sample counts must be at least 1");
    }
    println!("{}", header());
    let rows = match &args.master {
        None => {
            let threads = args.threads.unwrap_or_else(default_threads);
            measure_local(&args, &spps, threads, &reference, &mut print_row)?
        }
        Some(addr) => crate::remote::runtime()?.block_on(async {
            let client =
                crate::remote::connect(addr, args.key_file.as_deref(), None, false).await?;
            measure_farm(&args, client, &spps, &reference, &mut print_row).await
        })?,
    };
    let where_ = match &args.master {
        Some(m) => format!("farm at {m}"),
        None => "local".into(),
    };
    let title = format!(
        "{}: relMSE against time ({where_})",
        scene_name(&args.scene)
    );
    let (csv, svg) = write_outputs(&args.output, &rows, &title)?;
    eprintln!("wrote {} and {}", csv.display(), svg.display());
    Ok(())
}

fn print_row(r: &Row) {
    println!("{}", format_row(r));
}

fn scene_name(scene: &Path) -> String {
    scene
        .file_name()
        .map_or_else(|| "scene".into(), |s| s.to_string_lossy().into_owned())
}

/// Renders `args.scene` at each sample count on this machine.
pub(crate) fn measure_local(
    args: &Args,
    spps: &[u32],
    threads: usize,
    reference: &RgbImage,
    each: &mut dyn FnMut(&Row),
) -> anyhow::Result<Vec<Row>> {
    let mut rows = Vec::new();
    for &spp in spps {
        let settings = RenderSettings {
            // Against Tungsten's RGB reference: RGB transport.
            colour: Some(ColourMode::Rgb),
            spp: Some(spp),
            resolution: args.resolution,
            ..RenderSettings::default()
        };
        let (scene, _, _) = load_scene(&args.scene, &settings)?;
        let buckets = local_buckets(&scene);
        let t = Instant::now();
        let (film, stats) = render_film_with_stats(&scene, &buckets, threads, &|_| {});
        let wall_s = t.elapsed().as_secs_f64();
        let estimated = estimate(film.pixels());
        let mut meta = ExrMeta {
            attributes: vec![("rayfarm.spp".into(), spp.to_string())],
            window: None,
        };
        meta.push_estimate(&estimated);
        write_exr(&args.output.join(format!("spp{spp}.exr")), &film, &meta)?;
        let image = RgbImage::from_film(&film);
        let row = Row {
            spp,
            wall_s,
            samples_per_s: stats.samples as f64 / wall_s.max(1e-9),
            measured: measure(&image, reference, &args.reference)?,
            estimated,
        };
        each(&row);
        rows.push(row);
    }
    Ok(rows)
}

/// Submits `args.scene` through `client` once per sample count, as `rayfarm submit
/// --wait -o DIR/spp<N>.exr` would, and measures the fetched image.
pub(crate) async fn measure_farm(
    args: &Args,
    mut client: Client,
    spps: &[u32],
    reference: &RgbImage,
    each: &mut dyn FnMut(&Row),
) -> anyhow::Result<Vec<Row>> {
    let mut rows = Vec::new();
    for &spp in spps {
        let sub = crate::remote::load_submission(
            &args.scene,
            Some(spp),
            args.resolution,
            Some(ColourMode::Rgb),
            Split::Auto,
            0,
            0,
        )?;
        let job = crate::remote::submit_job(&mut client, sub, &args.scene).await?;
        let out = args.output.join(format!("spp{spp}.exr"));
        let status = crate::remote::wait_and_fetch(&mut client, job, &out).await?;
        let image = read_exr_rgb(&out)?;
        let wall_s = status.elapsed_s;
        let row = Row {
            spp,
            wall_s,
            samples_per_s: status.samples_total as f64 / wall_s.max(1e-9),
            measured: measure(&image, reference, &args.reference)?,
            estimated: status
                .estimated_error
                .with_context(|| format!("job {job} is done but reports no estimated error"))?,
        };
        each(&row);
        rows.push(row);
    }
    Ok(rows)
}

/// `image` against `reference`, downsampled to its size.
fn measure(image: &RgbImage, reference: &RgbImage, ref_path: &Path) -> anyhow::Result<Comparison> {
    let r = downsample_to(reference, image.width, image.height)
        .with_context(|| format!("reference {}", ref_path.display()))?;
    Ok(compare(image, &r)?)
}

/// Column names of the printed table.
fn header() -> String {
    format!(
        "{:>6} {:>9} {:>11} {:>10} {:>10} {:>10} {:>26} {:>7} {:>10} {:>8}",
        "spp",
        "wall s",
        "Msamples/s",
        "relMSE",
        "est relMSE",
        "RMSE",
        "mean bias R G B (%)",
        ">5% px",
        "est ±95%",
        "est/meas"
    )
}

fn format_row(r: &Row) -> String {
    let m = &r.measured;
    let bias = m.mean_bias.map(|b| format!("{:+.2}", 100.0 * b)).join(" ");
    let (est, half, ratio) = if known(&r.estimated) {
        (
            format!("{:.3e}", r.estimated.rel_mse),
            format!("{:.2}%", 100.0 * r.estimated.rel_error_95()),
            format!("{:.2}", r.estimated.rel_mse / m.rel_mse),
        )
    } else {
        ("n/a".into(), "n/a".into(), "n/a".into())
    };
    format!(
        "{:>6} {:>9.3} {:>11.3} {:>10.3e} {est:>10} {:>10.3e} {bias:>26} {:>6.2}% {half:>10} {ratio:>8}",
        r.spp,
        r.wall_s,
        r.samples_per_s / 1e6,
        m.rel_mse,
        m.rmse,
        100.0 * m.share_above_5pct
    )
}

/// Whether the estimate says anything: at one sample per pixel no pixel has a variance.
fn known(e: &ErrorEstimate) -> bool {
    e.unknown < e.pixels
}

/// `error.csv`: one line per sample count; empty estimate cells where it is unknown.
pub(crate) fn csv(rows: &[Row]) -> String {
    let mut s = String::from(
        "spp,wall_s,samples_per_s,rel_mse,rmse,mean_bias_r,mean_bias_g,mean_bias_b,\
         share_above_5pct,nonfinite,estimated_rel_mse,estimated_rel_error_95,estimated_unknown_pixels\n",
    );
    for r in rows {
        let m = &r.measured;
        let (est, half) = if known(&r.estimated) {
            (
                format!("{:e}", r.estimated.rel_mse),
                format!("{:e}", r.estimated.rel_error_95()),
            )
        } else {
            (String::new(), String::new())
        };
        let _ = writeln!(
            s,
            "{},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{},{est},{half},{}",
            r.spp,
            r.wall_s,
            r.samples_per_s,
            m.rel_mse,
            m.rmse,
            m.mean_bias[0],
            m.mean_bias[1],
            m.mean_bias[2],
            m.share_above_5pct,
            m.nonfinite,
            r.estimated.unknown
        );
    }
    s
}

/// The log–log figure: measured and estimated relMSE against wall time, and the slope
/// an unbiased renderer follows (error ∝ 1/time) through the first measured point.
pub(crate) fn chart(rows: &[Row], title: &str) -> LineChart {
    let pt = |x: f64, y: f64| Pt { x, y, lo: y, hi: y };
    let measured: Vec<Pt> = rows
        .iter()
        .map(|r| pt(r.wall_s, r.measured.rel_mse))
        .collect();
    let estimated: Vec<Pt> = rows
        .iter()
        .filter(|r| known(&r.estimated))
        .map(|r| pt(r.wall_s, r.estimated.rel_mse))
        .collect();
    let mut lines = vec![
        Line {
            label: "measured relMSE".into(),
            color: PALETTE[1].into(),
            dashed: false,
            markers: true,
            points: measured.clone(),
        },
        Line {
            label: "estimated relMSE".into(),
            color: PALETTE[0].into(),
            dashed: true,
            markers: true,
            points: estimated,
        },
    ];
    if let (Some(first), Some(last)) = (measured.first(), measured.last())
        && last.x > first.x
    {
        lines.push(Line {
            label: "∝ 1/time".into(),
            color: "#999999".into(),
            dashed: true,
            markers: false,
            points: vec![*first, pt(last.x, first.y * first.x / last.x)],
        });
    }
    LineChart {
        title: title.into(),
        x_label: "wall time (s)".into(),
        y_label: "relMSE".into(),
        log_x: true,
        log_y: true,
        lines,
        ..Default::default()
    }
}

/// Writes `error.csv` and `error.svg` into `dir`; returns their paths.
pub(crate) fn write_outputs(
    dir: &Path,
    rows: &[Row],
    title: &str,
) -> anyhow::Result<(PathBuf, PathBuf)> {
    let (csv_path, svg_path) = (dir.join("error.csv"), dir.join("error.svg"));
    std::fs::write(&csv_path, csv(rows))
        .with_context(|| format!("writing {}", csv_path.display()))?;
    std::fs::write(&svg_path, chart(rows, title).to_svg())
        .with_context(|| format!("writing {}", svg_path.display()))?;
    Ok((csv_path, svg_path))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cornell() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/cornell-box.pbrt")
    }

    fn args(dir: &Path, reference: PathBuf, master: Option<String>) -> Args {
        Args {
            scene: cornell(),
            reference,
            spp: vec![1, 8, 64],
            resolution: Some((16, 16)),
            master,
            key_file: None,
            threads: Some(2),
            output: dir.to_owned(),
        }
    }

    /// A 32×32 reference of the Cornell box at 256 spp (twice the test size, so the
    /// comparison downsamples it).
    fn reference(dir: &Path) -> PathBuf {
        let settings = RenderSettings {
            // Against Tungsten's RGB reference: RGB transport.
            colour: Some(ColourMode::Rgb),
            spp: Some(256),
            resolution: Some((32, 32)),
            ..RenderSettings::default()
        };
        let (scene, _, _) = load_scene(&cornell(), &settings).unwrap();
        let film = rayfarm_core::render::render_film(&scene, &local_buckets(&scene), 2, &|_| {});
        let path = dir.join("ref.exr");
        write_exr(&path, &film, &ExrMeta::default()).unwrap();
        path
    }

    fn parse_csv(text: &str) -> Vec<Vec<String>> {
        text.lines()
            .map(|l| l.split(',').map(str::to_owned).collect())
            .collect()
    }

    #[test]
    fn local_error_bench_writes_a_falling_curve_to_csv_and_svg() {
        let dir = tempfile::tempdir().unwrap();
        let a = args(dir.path(), reference(dir.path()), None);
        let reference = read_exr_rgb(&a.reference).unwrap();
        let mut seen = 0;
        let rows = measure_local(&a, &a.spp, 2, &reference, &mut |_| seen += 1).unwrap();
        assert_eq!(seen, 3);
        let (csv_path, svg_path) = write_outputs(dir.path(), &rows, "t").unwrap();

        let table = parse_csv(&std::fs::read_to_string(csv_path).unwrap());
        assert_eq!(table.len(), 1 + 3, "{table:?}");
        let col = |name: &str| table[0].iter().position(|c| c == name).unwrap();
        assert!(table.iter().all(|r| r.len() == table[0].len()));
        let spp: Vec<&str> = table[1..].iter().map(|r| r[col("spp")].as_str()).collect();
        assert_eq!(spp, ["1", "8", "64"]);
        let rel: Vec<f64> = table[1..]
            .iter()
            .map(|r| r[col("rel_mse")].parse().unwrap())
            .collect();
        // A 16×16 relMSE is ruled by its worst pixels (one firefly at 8 spp can outweigh
        // the rest), so only the ends are compared.
        assert!(rel[2] < rel[0], "relMSE {rel:?}");
        // At 1 spp no pixel has a variance: the estimate cell is empty, all pixels unknown.
        assert_eq!(table[1][col("estimated_rel_mse")], "");
        assert_eq!(table[1][col("estimated_unknown_pixels")], "256");
        for r in &table[2..] {
            let est: f64 = r[col("estimated_rel_mse")].parse().unwrap();
            assert!(est.is_finite() && est > 0.0, "{r:?}");
        }
        // The estimate falls with the samples as the measurement does.
        assert!(rows[2].estimated.rel_mse < rows[1].estimated.rel_mse);

        let svg = std::fs::read_to_string(svg_path).unwrap();
        assert!(svg.starts_with("<svg ") && svg.trim_end().ends_with("</svg>"));
        // Measured, estimated, and the 1/time slope.
        assert_eq!(svg.matches("<polyline").count(), 3);
        assert_eq!(svg.matches("<circle").count(), 3 + 2);
        // Every render is kept, with its estimate in the EXR.
        let attrs =
            rayfarm_core::image::read_exr_attributes(&dir.path().join("spp64.exr")).unwrap();
        assert!(
            attrs
                .iter()
                .any(|(n, _)| n == rayfarm_core::image::ESTIMATED_REL_MSE)
        );
    }

    #[test]
    fn farm_error_bench_goes_through_submit_and_reports_the_jobs_estimate() {
        let dir = tempfile::tempdir().unwrap();
        let reference_path = reference(dir.path());
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(async {
            let data = tempfile::tempdir().unwrap();
            let mut config = rayfarm_master::Config::new(data.path());
            config.heartbeat = std::time::Duration::from_millis(200);
            let master = rayfarm_master::Master::new(config).unwrap();
            let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
            let addr = listener.local_addr().unwrap().to_string();
            let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
            let m = master.clone();
            let server = tokio::spawn(async move {
                m.run(listener, async {
                    let _ = stopped.await;
                })
                .await
            });
            let mut wcfg = rayfarm_worker::Config::new(&addr, data.path().join("cache"));
            wcfg.threads = 2;
            wcfg.key = Some(master.key(rayfarm_protocol::Role::Worker));
            wcfg.tls_pin = master.tls_pin();
            let worker = rayfarm_worker::Worker::new(
                wcfg,
                std::sync::Arc::new(rayfarm_worker::CoreRenderer),
            );
            let (drain, drained) = tokio::sync::oneshot::channel::<()>();
            let w = tokio::spawn(worker.run(async {
                let _ = drained.await;
            }));

            let a = args(dir.path(), reference_path, Some(addr.clone()));
            let reference = read_exr_rgb(&a.reference).unwrap();
            let key_file = master.key_file(rayfarm_protocol::Role::Client);
            let client = crate::remote::connect(&addr, Some(&key_file), None, false)
                .await
                .unwrap();
            let rows = tokio::time::timeout(
                std::time::Duration::from_secs(120),
                measure_farm(&a, client, &[4, 64], &reference, &mut |_| {}),
            )
            .await
            .expect("the farm finished in time")
            .unwrap();
            assert_eq!(rows.len(), 2);
            for r in &rows {
                assert!(r.wall_s > 0.0 && r.samples_per_s > 0.0, "{r:?}");
                let e = r.estimated;
                assert!(e.rel_mse.is_finite() && e.rel_mse > 0.0, "{r:?}");
                assert_eq!((e.pixels, e.unknown), (256, 0));
                // The job's estimate is the estimate of the image it wrote.
                let attrs = rayfarm_core::image::read_exr_attributes(
                    &dir.path().join(format!("spp{}.exr", r.spp)),
                )
                .unwrap();
                let written = attrs
                    .iter()
                    .find(|(n, _)| n == rayfarm_core::image::ESTIMATED_REL_MSE)
                    .map(|(_, v)| v.parse::<f64>().unwrap());
                assert_eq!(written, Some(e.rel_mse));
            }
            assert!(rows[1].measured.rel_mse < rows[0].measured.rel_mse);
            let _ = drain.send(());
            let _ = tokio::time::timeout(std::time::Duration::from_secs(30), w).await;
            let _ = stop.send(());
            server.await.unwrap().unwrap();
        });
    }
}
