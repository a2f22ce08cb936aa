//! `rayfarm report JOB`: where a job's time went, as the paper's Figure 1 draws it.
//!
//! Writes into the output folder: `nodes.svg` (buckets and busy seconds per node),
//! `time.png` (seconds per pixel, log-scaled heat map; only while the master still holds
//! the job's film), `owners.png` (which node rendered each pixel's samples, one colour per
//! node) and `report.json` (the numbers).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use rayfarm_protocol::{ClientToMaster, JobId, JobReport, MasterToClient, WorkerId};
use serde::Serialize;

use crate::remote::{MasterArg, runtime};

/// Arguments of `rayfarm report`.
#[derive(clap::Args)]
pub(crate) struct Args {
    #[command(flatten)]
    master: MasterArg,
    /// The job.
    job: JobId,
    /// Output folder (created).
    #[arg(short = 'o', long, default_value = "report")]
    out: PathBuf,
}

/// One node's share of the job.
#[derive(Debug, Default, Serialize)]
struct NodeShare {
    name: String,
    cpu_model: String,
    threads: u32,
    buckets: u32,
    samples: u64,
    /// Σ render seconds of its merged buckets, divided by its threads.
    busy_s: f64,
}

#[derive(Serialize)]
struct Summary<'a> {
    job: &'a rayfarm_protocol::JobStatus,
    nodes: Vec<NodeShare>,
    pixel_seconds_total: f64,
    pixel_seconds_max: f64,
}

/// Distinct colours for up to 12 nodes, then repeating.
const PALETTE: [[u8; 3]; 12] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
    [188, 189, 34],
    [23, 190, 207],
    [255, 215, 0],
    [0, 0, 128],
];

pub(crate) fn run(args: Args) -> anyhow::Result<()> {
    let report = runtime()?.block_on(async {
        let mut client = args.master.connect().await?;
        match client
            .request(ClientToMaster::Report { job: args.job })
            .await?
        {
            MasterToClient::Report(r) => Ok(*r),
            MasterToClient::Error { message } => bail!("{message}"),
            other => bail!("unexpected reply {other:?}"),
        }
    })?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let timed = write_all(&report, &args.out)?;
    eprintln!(
        "wrote nodes.svg, {}owners.png and report.json in {}",
        if timed { "time.png, " } else { "" },
        args.out.display()
    );
    Ok(())
}

fn shares(r: &JobReport) -> BTreeMap<WorkerId, NodeShare> {
    let mut out: BTreeMap<WorkerId, NodeShare> = BTreeMap::new();
    for b in &r.blocks {
        let s = out.entry(b.worker).or_default();
        s.buckets += 1;
        s.samples += b.bucket.sample_count();
        s.busy_s += b.render_s as f64;
    }
    for n in &r.nodes {
        if let Some(s) = out.get_mut(&n.id) {
            s.name = n.name.clone();
            s.cpu_model = n.cpu_model.clone();
            s.threads = n.threads;
            s.busy_s /= n.threads.max(1) as f64;
        }
    }
    out
}

/// Writes the report's files; returns whether `time.png` is among them.
fn write_all(r: &JobReport, dir: &Path) -> anyhow::Result<bool> {
    let shares = shares(r);
    let (w, h) = (r.job.width, r.job.height);
    let timed = r.time_s.len() == (w as usize) * (h as usize);
    if timed {
        write_time_map(r, &dir.join("time.png"))?;
    } else {
        eprintln!(
            "job {}: the master no longer holds its per-pixel times (it keeps the films of \
             its newest finished jobs only, or it restarted since): no time.png; the job's \
             EXR has them in its time layer",
            r.job.id
        );
    }
    // Owners: the node that rendered most samples of each pixel.
    let index: BTreeMap<WorkerId, usize> =
        shares.keys().enumerate().map(|(i, id)| (*id, i)).collect();
    let mut votes = vec![(0u32, usize::MAX); (w * h) as usize];
    for b in &r.blocks {
        let n = b.bucket.samples.len();
        let k = index[&b.worker];
        for y in b.bucket.rect.y0..b.bucket.rect.y1.min(h) {
            for x in b.bucket.rect.x0..b.bucket.rect.x1.min(w) {
                let v = &mut votes[(y * w + x) as usize];
                if n > v.0 {
                    *v = (n, k);
                }
            }
        }
    }
    let owners: Vec<u8> = votes
        .iter()
        .flat_map(|&(_, k)| {
            if k == usize::MAX {
                [0, 0, 0]
            } else {
                PALETTE[k % PALETTE.len()]
            }
        })
        .collect();
    rayfarm_core::image::write_png_rgb8(&dir.join("owners.png"), w, h, &owners)?;
    let nodes: Vec<NodeShare> = shares.into_values().collect();
    std::fs::write(dir.join("nodes.svg"), nodes_svg(&nodes))?;
    let summary = Summary {
        job: &r.job,
        pixel_seconds_total: r.time_s.iter().map(|&t| t as f64).sum(),
        pixel_seconds_max: r.time_s.iter().copied().fold(0.0f32, f32::max) as f64,
        nodes,
    };
    std::fs::write(
        dir.join("report.json"),
        serde_json::to_string_pretty(&summary)?,
    )?;
    Ok(timed)
}

/// Black → red → yellow → white.
/// `time.png`: log10 seconds per pixel between the 1st and 100th percentile.
fn write_time_map(r: &JobReport, path: &Path) -> anyhow::Result<()> {
    let (w, h) = (r.job.width, r.job.height);
    let mut sorted: Vec<f32> = r.time_s.iter().copied().filter(|t| *t > 0.0).collect();
    sorted.sort_by(f32::total_cmp);
    let lo = sorted
        .get(sorted.len() / 100)
        .copied()
        .unwrap_or(1e-9)
        .max(1e-9);
    let hi = sorted.last().copied().unwrap_or(1.0).max(lo * 1.0001);
    let heat: Vec<u8> = r
        .time_s
        .iter()
        .flat_map(|&t| {
            let x = ((t.max(lo) / lo).ln() / (hi / lo).ln()).clamp(0.0, 1.0);
            heat_colour(x)
        })
        .collect();
    rayfarm_core::image::write_png_rgb8(path, w, h, &heat)?;
    Ok(())
}

fn heat_colour(x: f32) -> [u8; 3] {
    let c = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    [c(3.0 * x), c(3.0 * x - 1.0), c(3.0 * x - 2.0)]
}

/// Two bars per node, scaled to their own maxima: buckets (left) and busy seconds.
fn nodes_svg(nodes: &[NodeShare]) -> String {
    let (bar_h, gap, left, width) = (14.0, 10.0, 180.0, 360.0);
    let max_b = nodes.iter().map(|n| n.buckets).max().unwrap_or(1).max(1) as f64;
    let max_s = nodes.iter().map(|n| n.busy_s).fold(1e-9, f64::max);
    let height = 40.0 + nodes.len() as f64 * (2.0 * bar_h + gap);
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{}" height="{height}" font-family="sans-serif" font-size="11">"#,
        left + width + 120.0
    );
    let _ = writeln!(
        s,
        r##"<text x="{left}" y="16">buckets (blue, max {max_b}) and busy seconds (orange, max {max_s:.2})</text>"##
    );
    for (i, n) in nodes.iter().enumerate() {
        let y = 30.0 + i as f64 * (2.0 * bar_h + gap);
        let wb = width * n.buckets as f64 / max_b;
        let ws = width * n.busy_s / max_s;
        let _ = writeln!(
            s,
            r##"<text x="4" y="{:.1}">{}</text><rect x="{left}" y="{y:.1}" width="{wb:.1}" height="{bar_h}" fill="#1f77b4"/><text x="{:.1}" y="{:.1}">{}</text><rect x="{left}" y="{:.1}" width="{ws:.1}" height="{bar_h}" fill="#ff7f0e"/><text x="{:.1}" y="{:.1}">{:.2} s</text>"##,
            y + bar_h,
            xml_escape(&n.name),
            left + wb + 4.0,
            y + bar_h - 3.0,
            n.buckets,
            y + bar_h,
            left + ws + 4.0,
            y + 2.0 * bar_h - 3.0,
            n.busy_s
        );
    }
    s.push_str("</svg>\n");
    s
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
