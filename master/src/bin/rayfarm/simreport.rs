//! `rayfarm sim-report`: the paper's figures from the simulator, FCFS against the
//! default policy, as SVG plots, `report.md` and `report.json` in one directory.
//!
//! The sweeps and their aggregation live in `rayfarm_master::sim::report`; this file
//! turns a `Report` into charts and prose, and writes the files.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use rayfarm_master::sim::report::{self, Report, ReportConfig, Series, Spread};
use rayfarm_master::sim::svg::{BarChart, BarSeries, Line, LineChart, Mark, PALETTE, Pt, Segment};
use rayfarm_master::sim::{Cluster, CostMap};

/// Reproduce the paper's figures 3, 4, 5 and 7 on modelled clusters.
#[derive(clap::Args)]
pub(crate) struct Args {
    /// The heterogeneous cluster (Figs. 4, 5, 7); nodes are added in file order.
    #[arg(long)]
    cluster: PathBuf,
    /// The homogeneous machine (Fig. 3).
    #[arg(long)]
    homogeneous: PathBuf,
    /// A render's EXR whose `time` layer gives each pixel's cost. Without: uniform cost.
    #[arg(long)]
    cost_map: Option<PathBuf>,
    /// Image size.
    #[arg(long, default_value = "900x900", value_parser = crate::remote::parse_resolution)]
    resolution: (u32, u32),
    /// Samples per pixel.
    #[arg(long, default_value_t = 16)]
    spp: u32,
    /// Seeds per point (1..=N); every point is their mean, with min–max error bars.
    #[arg(long, default_value_t = 3)]
    seeds: u32,
    /// Buckets of Figs. 3–5: a number (the paper's 81) or `auto`.
    #[arg(long, default_value = "81")]
    buckets: String,
    /// Relative spread of render times.
    #[arg(long, default_value_t = 0.05)]
    jitter: f64,
    /// Simulations run at once (default: the available cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Output directory (created).
    #[arg(short, long)]
    out: PathBuf,
}

pub(crate) fn run(args: Args) -> anyhow::Result<()> {
    let hetero = Cluster::load(&args.cluster)?;
    let homo = Cluster::load(&args.homogeneous)?;
    let (w, h) = args.resolution;
    let cost = CostMap::load(args.cost_map.as_deref(), w, h)?;
    if args.seeds == 0 {
        anyhow::bail!("--seeds must be at least 1");
    }
    let mut cfg = ReportConfig::new(hetero, homo, cost, w, h, args.spp);
    cfg.seeds = args.seeds;
    cfg.jitter = args.jitter;
    cfg.buckets = crate::sim::parse_buckets(&args.buckets)?;
    let threads = args
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let total = report::plan(&cfg).len();
    eprintln!("sim-report: {total} simulations on {threads} threads");
    let started = std::time::Instant::now();
    let step = total.div_ceil(20).max(1);
    let r = report::build(&cfg, threads, &|done, total| {
        if done % step == 0 || done == total {
            eprintln!(
                "  {done}/{total} ({:.0} %) after {:.1} s",
                100.0 * done as f64 / total as f64,
                started.elapsed().as_secs_f64()
            );
        }
    })?;
    let elapsed = started.elapsed().as_secs_f64();

    std::fs::create_dir_all(&args.out).with_context(|| format!("{}", args.out.display()))?;
    let write = |name: &str, text: &str| -> anyhow::Result<()> {
        let path = args.out.join(name);
        std::fs::write(&path, text).with_context(|| format!("{}", path.display()))
    };
    write("report.json", &(serde_json::to_string_pretty(&r)? + "\n"))?;
    write("fig3-homogeneous.svg", &fig3(&r).to_svg())?;
    write("fig4-heterogeneous.svg", &fig4(&r).to_svg())?;
    write("fig5-load.svg", &fig5(&r).to_svg())?;
    write("fig7-buckets.svg", &fig7(&r).to_svg())?;
    let command = command_line(&args, &cfg);
    write("report.md", &markdown(&r, &args, &command, elapsed))?;
    eprintln!(
        "sim-report: wrote {} in {elapsed:.1} s",
        args.out.join("report.md").display()
    );
    Ok(())
}

fn color(policy: &str) -> String {
    let i = report::POLICIES
        .iter()
        .position(|p| *p == policy)
        .unwrap_or(0);
    PALETTE[i % PALETTE.len()].into()
}

fn pts(s: &Series) -> Vec<Pt> {
    s.points.iter().map(|p| pt(p.x, p.y)).collect()
}

/// One series as a solid (or dashed) line with markers, in its policy's colour.
fn series_line(s: &Series, label: String, dashed: bool) -> Line {
    Line {
        label,
        color: color(&s.policy),
        dashed,
        markers: true,
        points: pts(s),
    }
}

/// A point of an ideal line, exact (no spread).
fn exact(x: f64, y: f64) -> Pt {
    Pt { x, y, lo: y, hi: y }
}

fn pt(x: f64, y: Spread) -> Pt {
    Pt {
        x,
        y: y.mean,
        lo: y.min,
        hi: y.max,
    }
}

fn ideal(label: &str, points: Vec<Pt>) -> Line {
    Line {
        label: label.into(),
        color: "#777".into(),
        dashed: true,
        markers: false,
        points,
    }
}

fn fig3(r: &Report) -> LineChart {
    let n = r.fig3.first().map_or(1, |s| s.points.len());
    let mut lines: Vec<Line> = r
        .fig3
        .iter()
        .map(|s| series_line(s, s.policy.clone(), false))
        .collect();
    lines.insert(
        0,
        ideal(
            "ideal",
            (1..=n).map(|k| exact(k as f64, k as f64)).collect(),
        ),
    );
    LineChart {
        title: "Fig. 3: homogeneous machine, speedup vs CPUs".into(),
        x_label: "number of CPUs".into(),
        y_label: "speedup T(1) / T(k)".into(),
        x_ticks: (1..=n).map(|k| k as f64).collect(),
        lines,
        ..Default::default()
    }
}

fn fig4(r: &Report) -> LineChart {
    let mut lines: Vec<Line> = r
        .fig4
        .iter()
        .map(|s| {
            let label = format!("{} / {} split", s.policy, s.split);
            series_line(s, label, s.split != "pixels")
        })
        .collect();
    let mut ideal_pts = vec![exact(0.0, 0.0)];
    ideal_pts.extend(
        r.fig4_order
            .iter()
            .map(|a| exact(a.accumulated, a.accumulated)),
    );
    lines.insert(0, ideal("ideal: y = Σ speed", ideal_pts));
    LineChart {
        title: "Fig. 4: heterogeneous cluster, nodes added in host-list order".into(),
        x_label: "accumulated relative performance Σ speed".into(),
        y_label: format!("speedup T({}) / T(cluster)", r.fig4_reference),
        lines,
        ..Default::default()
    }
}

fn fig5(r: &Report) -> BarChart {
    BarChart {
        title: "Fig. 5: load per node, full cluster, pixel split".into(),
        y_label: "seconds".into(),
        categories: r
            .fig5
            .first()
            .map(|l| l.nodes.iter().map(|n| n.name.clone()).collect())
            .unwrap_or_default(),
        series: r
            .fig5
            .iter()
            .map(|l| BarSeries {
                label: l.policy.clone(),
                color: color(&l.policy),
                segments: vec![
                    Segment {
                        label: "busy".into(),
                        opacity: 1.0,
                        values: l.nodes.iter().map(|n| pt(0.0, n.busy_s)).collect(),
                    },
                    Segment {
                        label: "idle".into(),
                        opacity: 0.3,
                        values: l.nodes.iter().map(|n| pt(0.0, n.idle_s)).collect(),
                    },
                ],
            })
            .collect(),
    }
}

fn fig7(r: &Report) -> LineChart {
    let mut lines: Vec<Line> = r
        .fig7
        .iter()
        .map(|s| series_line(s, s.policy.clone(), false))
        .collect();
    lines.insert(
        0,
        ideal("ideal", r.fig7_ideal.iter().map(|p| pt(p.x, p.y)).collect()),
    );
    LineChart {
        title: "Fig. 7: render time vs buckets, full cluster, pixel split".into(),
        x_label: "number of buckets (◆ = auto)".into(),
        y_label: "render time (s)".into(),
        log_x: true,
        log_y: false,
        x_ticks: r
            .fig7
            .first()
            .map(|s| s.points.iter().map(|p| p.x).collect())
            .unwrap_or_default(),
        lines,
        marks: r
            .fig7_auto
            .iter()
            .map(|a| Mark {
                label: format!("auto {} ({})", a.buckets, a.policy),
                color: color(&a.policy),
                at: pt(a.buckets as f64, a.makespan_s),
            })
            .collect(),
    }
}

fn command_line(args: &Args, cfg: &ReportConfig) -> String {
    let mut c = format!(
        "rayfarm sim-report --cluster {} --homogeneous {}",
        args.cluster.display(),
        args.homogeneous.display()
    );
    if let Some(p) = &args.cost_map {
        let _ = write!(c, " --cost-map {}", p.display());
    }
    let _ = write!(
        c,
        " --resolution {}x{} --spp {} --seeds {} --buckets {} --jitter {} -o {}",
        cfg.width,
        cfg.height,
        cfg.spp,
        cfg.seeds,
        args.buckets,
        cfg.jitter,
        args.out.display()
    );
    c
}

/// `mean (min–max)`.
fn ms(s: Spread, digits: usize) -> String {
    format!("{:.d$} ({:.d$}–{:.d$})", s.mean, s.min, s.max, d = digits)
}

fn markdown(r: &Report, args: &Args, command: &str, elapsed: f64) -> String {
    let mut m = String::new();
    let name = |p: &Path| p.display().to_string();
    let _ = writeln!(
        m,
        "# The paper's figures, simulated: FCFS against notail\n\n\
         Johansson, Nilsson, Söderström, Museth, *Distributed Ray Tracing in an Open Source \
         Environment*, SIGRAD 2006: its figures 3, 4, 5 and 7, reproduced with `rayfarm`'s \
         cluster simulator driving the real scheduler. `fcfs` is the paper's \
         first-come-first-served bucket queue; `notail` is rayfarm's default policy. \
         Nothing here is measured on real machines: node speeds are derived (see the comments \
         in `{}`), render cost per pixel comes from {}.\n\n\
         Generated by\n\n```\n{command}\n```\n\n\
         {}×{} pixels, {} samples per pixel, {} buckets for Figs. 3–5, {} % render-time \
         jitter. Every point is the mean over seeds 1..={}; error bars and ranges in \
         parentheses are min–max over the seeds. {} distinct simulations in {elapsed:.1} s; \
         every one merged every sample exactly once: {}.\n",
        name(&args.cluster),
        args.cost_map
            .as_ref()
            .map_or("a uniform cost".to_owned(), |p| format!(
                "the `time` and `spp` layers of `{}` (a render's EXR as `rayfarm render` \
                 writes it, resampled to the simulated resolution)",
                name(p)
            )),
        r.width,
        r.height,
        r.spp,
        r.buckets.map_or("auto".to_owned(), |b| b.to_string()),
        r.jitter * 100.0,
        r.seeds,
        r.runs,
        if r.all_complete { "yes" } else { "**no**" },
    );

    let _ = writeln!(
        m,
        "## Headline\n\nFull heterogeneous cluster. Efficiency = ideal makespan (the realised \
         work over the summed speed) / makespan.\n\n\
         | | {} |\n|---|{}",
        r.headline
            .iter()
            .map(|h| h.policy.as_str())
            .collect::<Vec<_>>()
            .join(" | "),
        "---|".repeat(r.headline.len())
    );
    let row = |m: &mut String, label: &str, f: &dyn Fn(&report::Headline) -> String| {
        let cells: Vec<String> = r.headline.iter().map(f).collect();
        let _ = writeln!(m, "| {label} | {} |", cells.join(" | "));
    };
    row(&mut m, "efficiency at auto (split, buckets)", &|h| {
        format!(
            "**{}** ({}, {})",
            ms(h.efficiency_auto, 3),
            h.split_auto,
            h.buckets_auto
        )
    });
    row(&mut m, "efficiency at 81 buckets, pixel split", &|h| {
        format!("**{}**", ms(h.efficiency_81, 3))
    });
    row(&mut m, "best fixed bucket count (Fig. 7)", &|h| {
        format!(
            "{}: {} s",
            h.best_fixed_buckets,
            ms(h.best_fixed_makespan_s, 3)
        )
    });
    row(&mut m, "auto bucket count, pixel split", &|h| {
        let a = r.fig7_auto.iter().find(|a| a.policy == h.policy);
        format!(
            "{}: {} s",
            a.map_or(0, |a| a.buckets),
            ms(h.auto_makespan_s, 3)
        )
    });
    row(&mut m, "best fixed / auto makespan", &|h| {
        format!("{:.3}", h.best_fixed_over_auto)
    });
    row(&mut m, "splits, copies at auto", &|h| {
        format!("{:.1}, {:.1}", h.splits.mean, h.copies.mean)
    });
    row(&mut m, "scheduler CPU per job at auto (ms)", &|h| {
        let s = h.scheduler_cpu_s;
        format!(
            "{:.2} ({:.2}–{:.2})",
            s.mean * 1e3,
            s.min * 1e3,
            s.max * 1e3
        )
    });
    let _ = writeln!(
        m,
        "\nA best-fixed/auto ratio above 1 means auto beats every fixed count of Fig. 7; \
         below 1, some fixed count (chosen with hindsight) was faster. Scheduler CPU is \
         measured wall time inside the scheduler, not simulated, so it varies run to run.\n"
    );

    let curve_table = |m: &mut String, x: &str, series: &[Series], digits: usize| {
        let _ = writeln!(
            m,
            "| {x} | {} |\n|---|{}",
            series
                .iter()
                .map(|s| format!("{} / {}", s.policy, s.split))
                .collect::<Vec<_>>()
                .join(" | "),
            "---|".repeat(series.len())
        );
        for i in 0..series.first().map_or(0, |s| s.points.len()) {
            let cells: Vec<String> = series.iter().map(|s| ms(s.points[i].y, digits)).collect();
            let _ = writeln!(
                m,
                "| {} | {} |",
                format_x(series[0].points[i].x),
                cells.join(" | ")
            );
        }
        m.push('\n');
    };

    let _ = writeln!(
        m,
        "## Fig. 3: homogeneous machine\n\n![Fig. 3](fig3-homogeneous.svg)\n\n\
         `{}`, its first k CPUs; speedup = T(1 CPU) / T(k CPUs) per seed. Ideal: k.\n",
        name(&args.homogeneous)
    );
    curve_table(&mut m, "CPUs", &r.fig3, 3);

    let _ = writeln!(
        m,
        "## Fig. 4: heterogeneous cluster\n\n![Fig. 4](fig4-heterogeneous.svg)\n\n\
         Nodes are added one at a time in host-list (file) order; x = Σ speed of the nodes \
         present (the accumulated relative performance), speedup = T(`{}` alone) / \
         T(cluster) per seed, with the same policy and split. Ideal: y = x. The sample split \
         with {} buckets and {} samples per pixel cuts the image into a few tiles × one-sample \
         ranges (see `split::buckets`).\n\nOrder:\n",
        r.fig4_reference,
        r.buckets.map_or("auto".to_owned(), |b| b.to_string()),
        r.spp
    );
    for (i, a) in r.fig4_order.iter().enumerate() {
        let _ = writeln!(
            m,
            "{}. `{}` (speed {:.2}) → Σ {:.2}",
            i + 1,
            a.name,
            a.speed,
            a.accumulated
        );
    }
    m.push('\n');
    curve_table(&mut m, "Σ speed", &r.fig4, 2);

    let _ = writeln!(
        m,
        "## Fig. 5: load per node\n\n![Fig. 5](fig5-load.svg)\n\n\
         The full cluster, pixel split; busy = seconds rendering per core, idle = present \
         but not rendering (waiting for work, or done while others finish).\n"
    );
    let _ = writeln!(
        m,
        "| node | speed | {} |\n|---|---|{}",
        r.fig5
            .iter()
            .map(|l| format!("{0} busy s | {0} idle s | {0} buckets", l.policy))
            .collect::<Vec<_>>()
            .join(" | "),
        "---|---|---|".repeat(r.fig5.len())
    );
    for i in 0..r.fig5.first().map_or(0, |l| l.nodes.len()) {
        let n0 = &r.fig5[0].nodes[i];
        let cells: Vec<String> = r
            .fig5
            .iter()
            .map(|l| {
                let n = &l.nodes[i];
                format!(
                    "{} | {} | {:.1}",
                    ms(n.busy_s, 3),
                    ms(n.idle_s, 3),
                    n.buckets.mean
                )
            })
            .collect();
        let _ = writeln!(
            m,
            "| {} | {:.2} | {} |",
            n0.name,
            n0.speed,
            cells.join(" | ")
        );
    }
    let cells: Vec<String> = r
        .fig5
        .iter()
        .map(|l| format!("makespan {} s | | ", ms(l.makespan_s, 3)))
        .collect();
    let _ = writeln!(m, "| | | {} |\n", cells.join(" | "));

    let _ = writeln!(
        m,
        "## Fig. 7: render time against buckets\n\n![Fig. 7](fig7-buckets.svg)\n\n\
         The full cluster, pixel split, makespan in seconds. ◆ marks what `--buckets auto` \
         picks: {}.\n",
        r.fig7_auto
            .iter()
            .map(|a| format!("{} for {} ({} s)", a.buckets, a.policy, ms(a.makespan_s, 3)))
            .collect::<Vec<_>>()
            .join(", ")
    );
    curve_table(&mut m, "buckets", &r.fig7, 3);
    let _ = writeln!(
        m,
        "Ideal makespan per count: {}.\n\n\
         ## What this is not\n\n\
         - Not the paper's numbers: its node table, scene and resolution were not available; \
         the cluster is a plausible mix between its two named end points, speeds derived from \
         SPEC CPU2000 (±15 %).\n\
         - Times are simulated: rendering follows the cost map at each node's speed, links \
         have bandwidth and latency, the master's link is shared; the scheduler is the real \
         one, fed simulated time.\n\
         - Photon mapping (the paper's third mode) is not modelled.",
        r.fig7_ideal
            .iter()
            .map(|p| format!("{} → {:.3} s", p.x, p.y.mean))
            .collect::<Vec<_>>()
            .join(", ")
    );
    m
}

fn format_x(x: f64) -> String {
    if x == x.round() {
        format!("{}", x as i64)
    } else {
        format!("{x:.2}")
    }
}
