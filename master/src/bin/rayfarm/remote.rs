//! `rayfarm submit | status | cancel | fetch`: the client side of the farm.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, bail};
use rayfarm_core::description::ColourMode;
use rayfarm_core::estimate::ErrorEstimate;
use rayfarm_master::client::Client;
use rayfarm_protocol::text::{escape, escape_cut};
use rayfarm_protocol::{
    ClientToMaster, ImageKind, JobId, JobState, JobStatus, MasterToClient, NodeState, Split,
    StatusReport, Submission,
};

/// The master's address: `--master`, else `RAYFARM_MASTER`, else 127.0.0.1:7878; the
/// client key that proves we may use it; and how to reach it (TLS to the pin its key file
/// holds, unless told otherwise).
#[derive(clap::Args, Clone)]
pub(crate) struct MasterArg {
    /// The master's address.
    #[arg(long, env = "RAYFARM_MASTER", default_value = "127.0.0.1:7878")]
    pub(crate) master: String,
    /// The master's client key (`client.key` in its data dir, which also holds the pin of
    /// the master's TLS certificate; default: that file under ./rayfarm-data when it
    /// exists). Refused when group or others may read it.
    #[arg(long, env = "RAYFARM_KEY_FILE", value_name = "PATH")]
    pub(crate) key_file: Option<PathBuf>,
    /// Trust only the master certificate with this SHA-256 fingerprint (the hex digits, or
    /// a file holding them, such as its tls.pin) instead of the key file's pin.
    #[arg(long, env = "RAYFARM_TLS_PIN", value_name = "PIN|PATH",
          value_parser = rayfarm_protocol::tls::Pin::from_arg)]
    pub(crate) tls_pin: Option<rayfarm_protocol::tls::Pin>,
    /// Speak plain TCP, not TLS, to a master started with --insecure-plaintext: anyone
    /// on the network can read the traffic.
    #[arg(long, env = "RAYFARM_INSECURE_PLAINTEXT", conflicts_with = "tls_pin")]
    pub(crate) insecure_plaintext: bool,
}

impl MasterArg {
    /// Connects to the master with the client key (over TLS unless told otherwise).
    pub(crate) async fn connect(&self) -> anyhow::Result<Client> {
        connect(
            &self.master,
            self.key_file.as_deref(),
            self.tls_pin,
            self.insecure_plaintext,
        )
        .await
    }
}

/// Where a master run from this directory keeps its client key.
const DEFAULT_CLIENT_KEY: &str = "rayfarm-data/client.key";

/// The client key file: `path`, else the default file when it exists.
pub(crate) fn client_key_file(path: Option<&Path>) -> anyhow::Result<PathBuf> {
    match path {
        Some(p) => Ok(p.to_path_buf()),
        None if Path::new(DEFAULT_CLIENT_KEY).exists() => Ok(PathBuf::from(DEFAULT_CLIENT_KEY)),
        None => bail!(
            "no client key: pass --key-file or set RAYFARM_KEY_FILE \
             (the master writes client.key in its data dir)"
        ),
    }
}

/// Connects to the master at `addr` with the client key file `key_file` (or the
/// default): over TLS to `tls_pin` or the file's pin, or plain TCP with
/// `insecure_plaintext`.
pub(crate) async fn connect(
    addr: &str,
    key_file: Option<&Path>,
    tls_pin: Option<rayfarm_protocol::tls::Pin>,
    insecure_plaintext: bool,
) -> anyhow::Result<Client> {
    let path = client_key_file(key_file)?;
    Client::connect_key_file(addr, &path, tls_pin, insecure_plaintext)
        .await
        .with_context(|| format!("the master at {addr}, with the key in {}", path.display()))
}

/// Arguments of `rayfarm submit`.
#[derive(clap::Args)]
pub(crate) struct SubmitArgs {
    /// Scene file (.pbrt).
    pub(crate) scene: PathBuf,
    #[command(flatten)]
    pub(crate) master: MasterArg,
    /// Samples per pixel (overrides the scene).
    #[arg(long)]
    pub(crate) spp: Option<u32>,
    /// Resolution WxH (overrides the scene).
    #[arg(long, value_parser = parse_resolution)]
    pub(crate) resolution: Option<(u32, u32)>,
    /// How paths carry colour: spectral (as pbrt-v4 renders, the default for pbrt-v4
    /// files) or rgb (faster; what Tungsten's and Mitsuba's RGB references show).
    #[arg(long, value_parser = parse_colour)]
    pub(crate) colour: Option<ColourMode>,
    /// How to cut the image into buckets: pixels, samples, tiles, or auto (the master
    /// chooses split and bucket count). An sppm or causticpath job split by samples
    /// renders each photon pass whole on one worker, which shoots it (auto: when there
    /// are two passes or more per render thread).
    #[arg(long, default_value = "auto")]
    pub(crate) split: Split,
    /// How many buckets (0: the master chooses from the image and the connected threads).
    #[arg(long, default_value_t = 0)]
    pub(crate) buckets: u32,
    /// Higher runs first.
    #[arg(long, default_value_t = 0)]
    pub(crate) priority: i32,
    /// The job's name in status and reports (default: the scene's directory and file
    /// stem, e.g. `cornell-box/scene-v4`).
    #[arg(long)]
    pub(crate) name: Option<String>,
    /// Wait for the job, show progress, and write the image.
    #[arg(long)]
    pub(crate) wait: bool,
    /// Where `--wait` writes the image (a PNG preview goes beside it); default JOB.exr.
    #[arg(short = 'o', long)]
    pub(crate) output: Option<PathBuf>,
    #[command(flatten)]
    pub(crate) adaptive: crate::render::AdaptiveArgs,
}

/// `WxH` → (w, h).
/// `--colour`: `spectral` or `rgb`.
pub(crate) fn parse_colour(s: &str) -> Result<ColourMode, String> {
    ColourMode::from_name(s).ok_or_else(|| format!("{s:?}: expected spectral or rgb"))
}

pub(crate) fn parse_resolution(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("{s:?}: expected WxH, e.g. 640x480"))?;
    let p = |v: &str| v.trim().parse::<u32>().map_err(|e| format!("{s:?}: {e}"));
    let (w, h) = (p(w)?, p(h)?);
    if w == 0 || h == 0 {
        return Err(format!("{s:?}: both sides must be at least 1"));
    }
    Ok((w, h))
}

/// Arguments of `rayfarm status`.
#[derive(clap::Args)]
pub(crate) struct StatusArgs {
    #[command(flatten)]
    pub(crate) master: MasterArg,
    /// Print the report as JSON (`jobs` and `nodes`).
    #[arg(long)]
    pub(crate) json: bool,
}

/// Arguments of `rayfarm cancel`.
#[derive(clap::Args)]
pub(crate) struct CancelArgs {
    /// The job id `submit` printed.
    pub(crate) job: JobId,
    #[command(flatten)]
    pub(crate) master: MasterArg,
}

/// Arguments of `rayfarm fetch`.
#[derive(clap::Args)]
pub(crate) struct FetchArgs {
    /// The job id `submit` printed.
    pub(crate) job: JobId,
    #[command(flatten)]
    pub(crate) master: MasterArg,
    /// Where to write the EXR (a PNG preview goes beside it).
    #[arg(short = 'o', long)]
    pub(crate) output: PathBuf,
}

pub(crate) fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?)
}

/// Parses the scene, applies overrides, and packs it with its assets; prints warnings.
#[allow(clippy::too_many_arguments)]
pub(crate) fn load_submission(
    scene: &Path,
    spp: Option<u32>,
    resolution: Option<(u32, u32)>,
    colour: Option<ColourMode>,
    split: Split,
    buckets: u32,
    priority: i32,
) -> anyhow::Result<Submission> {
    let overrides = rayfarm_core::render::Overrides {
        spp,
        resolution,
        colour,
        ..Default::default()
    };
    let (sub, warnings) = rayfarm_master::submission::load_with_warnings(
        scene, &overrides, split, buckets, priority,
    )?;
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    Ok(sub)
}

pub(crate) fn submit(args: SubmitArgs) -> anyhow::Result<()> {
    let mut sub = load_submission(
        &args.scene,
        args.spp,
        args.resolution,
        args.colour,
        args.split,
        args.buckets,
        args.priority,
    )?;
    if let Some(e) = args.adaptive.target_error {
        rayfarm_master::submission::make_adaptive(&mut sub, e, args.adaptive.max_spp);
    }
    if let Some(name) = args.name {
        sub.name = name;
    }
    runtime()?.block_on(async {
        let mut client = args.master.connect().await?;
        let job = submit_job(&mut client, sub, &args.scene).await?;
        println!("{job}");
        std::io::stdout().flush()?;
        if args.wait {
            let out = args
                .output
                .unwrap_or_else(|| PathBuf::from(format!("{job}.exr")));
            wait_and_fetch(&mut client, job, &out).await?;
        }
        Ok(())
    })
}

/// Queues `sub` (parsed from `scene`, named in errors); returns the job's id.
pub(crate) async fn submit_job(
    client: &mut Client,
    sub: Submission,
    scene: &Path,
) -> anyhow::Result<JobId> {
    match client
        .request(ClientToMaster::Submit(Box::new(sub)))
        .await?
    {
        MasterToClient::Submitted { job } => Ok(job),
        MasterToClient::Error { message } => bail!("{}: {message}", scene.display()),
        other => bail!("unexpected reply {other:?}"),
    }
}

/// What `submit --wait` does once the job is queued: waits with a progress bar, writes
/// the image to `out` (and the PNG beside it), and prints the job's time and estimated
/// error. Returns the final status.
pub(crate) async fn wait_and_fetch(
    client: &mut Client,
    job: JobId,
    out: &Path,
) -> anyhow::Result<JobStatus> {
    let done = wait_with_progress(client, job).await?;
    fetch_to(client, job, out).await?;
    println!("{}", finished_line(&done));
    Ok(done)
}

/// `job 3 done in 12.35 s (11.80 s rendering), 1.234 Msamples/s, estimated error …`.
pub(crate) fn finished_line(j: &JobStatus) -> String {
    let render = match (j.started_s, j.finished_s) {
        (Some(a), Some(b)) => format!(" ({:.2} s rendering)", b - a),
        _ => String::new(),
    };
    let error = j.estimated_error.map_or_else(
        || "no error estimate".to_string(),
        |e| describe_estimate(&e),
    );
    format!(
        "job {} {} in {:.2} s{render}, {:.3} Msamples/s, estimated error {error}",
        j.id,
        state_word(j.state),
        j.elapsed_s,
        j.samples_per_sec / 1e6
    )
}

/// `relMSE 1.23e-3, ±6.9% per pixel (95%, RMS)`, and a warning when pixels without a
/// variance make it a lower bound.
pub(crate) fn describe_estimate(e: &ErrorEstimate) -> String {
    let mut s = format!(
        "relMSE {:.3e}, ±{:.2}% per pixel (95%, RMS)",
        e.rel_mse,
        100.0 * e.rel_error_95()
    );
    if e.unknown > 0 {
        s += &format!(
            "; a lower bound: {} of {} pixels have fewer than 2 samples",
            e.unknown, e.pixels
        );
    }
    s
}

/// Polls the job's status with a progress bar until it is final; fails unless done,
/// else returns its final status.
pub(crate) async fn wait_with_progress(
    client: &mut Client,
    job: JobId,
) -> anyhow::Result<JobStatus> {
    let bar = indicatif::ProgressBar::new(1);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} samples  {msg}  ETA {eta}")
            .expect("a valid template"),
    );
    loop {
        let report = status(client).await?;
        let j = report
            .jobs
            .iter()
            .find(|j| j.id == job)
            .with_context(|| format!("the master forgot job {job}"))?;
        bar.set_length(j.samples_total);
        bar.set_position(j.samples_done);
        let pass = j.adaptive.map(|a| format!("  {}", adaptive_words(&a)));
        bar.set_message(format!(
            "{:.3} Msamples/s{}",
            j.samples_per_sec / 1e6,
            pass.unwrap_or_default()
        ));
        if j.state.is_final() {
            bar.finish();
            match j.state {
                JobState::Done => return Ok(j.clone()),
                s => bail!(
                    "job {job} {}{}",
                    state_word(s),
                    j.error
                        .as_deref()
                        .map(|e| format!(": {}", escape(e)))
                        .unwrap_or_default()
                ),
            }
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}

pub(crate) async fn status(client: &mut Client) -> anyhow::Result<StatusReport> {
    match client.request(ClientToMaster::Status).await? {
        MasterToClient::Status(r) => Ok(r),
        MasterToClient::Error { message } => bail!("{}", escape(&message)),
        other => bail!("unexpected reply {other:?}"),
    }
}

/// Fetches a finished job's image to `out` (EXR) and `out` with `.png`, part by part:
/// each file is written as it arrives, to a temporary name renamed into place once whole.
pub(crate) async fn fetch_to(client: &mut Client, job: JobId, out: &Path) -> anyhow::Result<()> {
    let png_path = out.with_extension("png");
    for (kind, path) in [(ImageKind::Exr, out), (ImageKind::Png, png_path.as_path())] {
        let tmp = path.with_extension("part");
        let mut file = std::io::BufWriter::new(
            std::fs::File::create(&tmp).with_context(|| format!("writing {}", tmp.display()))?,
        );
        let fetched = client.fetch(job, kind, &mut file).await;
        let written = fetched.map_err(anyhow::Error::from).and_then(|_| {
            std::io::Write::flush(&mut file)?;
            drop(file);
            std::fs::rename(&tmp, path)?;
            Ok(())
        });
        if let Err(e) = written {
            let _ = std::fs::remove_file(&tmp);
            return Err(e.context(format!("fetching job {job}'s {}", path.display())));
        }
    }
    eprintln!("wrote {} and {}", out.display(), png_path.display());
    Ok(())
}

pub(crate) fn state_word(s: JobState) -> &'static str {
    match s {
        JobState::Queued => "queued",
        JobState::Running => "running",
        JobState::Done => "done",
        JobState::Failed => "failed",
        JobState::Cancelled => "cancelled",
    }
}

pub(crate) fn run_status(args: StatusArgs) -> anyhow::Result<()> {
    let report = runtime()?.block_on(async {
        let mut client = args.master.connect().await?;
        status(&mut client).await
    })?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", format_status(&report));
    }
    Ok(())
}

/// The human-readable status: a jobs table and a nodes table. What the master sends is
/// printed escaped ([`escape_cut`]), whatever it is: its strings come from peers.
pub(crate) fn format_status(r: &StatusReport) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    if let Some(why) = &r.refusing {
        let _ = writeln!(s, "THE MASTER ACCEPTS NO JOB: it {}\n", escape(why));
    }
    let _ = writeln!(
        s,
        "{:>4}  {:<24} {:<9} {:>6}  {:<7} {:>13}  {:>10} {:>9} {:>9}  {:<18}",
        "JOB",
        "NAME",
        "STATE",
        "DONE",
        "SPLIT",
        "BUCKETS",
        "Msamples/s",
        "TIME s",
        "LEFT s",
        "EST. ERROR (95%)"
    );
    for j in &r.jobs {
        let _ = writeln!(
            s,
            "{:>4}  {:<24} {:<9} {:>5.1}%  {:<7} {:>6}/{:<6}  {:>10.3} {:>9.2} {:>9}  {}",
            j.id,
            escape_cut(&j.name, 24),
            state_word(j.state),
            j.progress * 100.0,
            j.split.word(),
            j.buckets_done,
            j.buckets,
            j.samples_per_sec / 1e6,
            j.elapsed_s,
            time_left(j),
            j.estimated_error
                .map_or_else(|| "-".to_string(), |e| short_estimate(&e))
        );
        if let Some(a) = &j.adaptive {
            let _ = writeln!(s, "      {}", adaptive_words(a));
        }
        if let Some(p) = &j.photons {
            let _ = writeln!(s, "      {}", photon_words(p, j.state));
        }
    }
    s.push('\n');
    s.push_str(&format_nodes(r));
    s
}

/// A running job's time left at its rate so far: its samples to go over its samples per
/// second, `≥` before it for an adaptive job (its later passes are not planned yet); `-`
/// when it is not running or has no rate yet.
fn time_left(j: &JobStatus) -> String {
    if j.state != JobState::Running || j.samples_per_sec <= 0.0 {
        return "-".into();
    }
    let left = j.samples_total.saturating_sub(j.samples_done) as f64 / j.samples_per_sec;
    let bound = if j.adaptive.is_some() { "≥" } else { "" };
    format!("{bound}{left:.0}")
}

/// An adaptive job's plan in words: pass, spp range, tiles stopped.
pub(crate) fn adaptive_words(a: &rayfarm_core::adaptive::Progress) -> String {
    format!(
        "adaptive to {}: pass {}, {}–{} spp (cap {}), {}/{} tiles converged, {} capped",
        a.target_error, a.pass, a.spp_min, a.spp_max, a.max_spp, a.converged, a.tiles, a.capped
    )
}

/// A photon job's passes in words: `photon pass 3 of 16, shooting (20000 paths a pass);
/// 40000 paths shot, 81234 photons stored`; once the job is over, `16 photon passes
/// done`, or the pass it ended in (`photon pass 3 of 16, cancelled`).
pub(crate) fn photon_words(p: &rayfarm_protocol::PhotonProgress, state: JobState) -> String {
    let passes = match state {
        JobState::Done => format!("{} photon passes done", p.passes),
        JobState::Failed | JobState::Cancelled => format!(
            "photon pass {} of {}, {}",
            p.pass + 1,
            p.passes,
            state_word(state)
        ),
        JobState::Queued | JobState::Running => format!(
            "photon pass {} of {}, {}",
            p.pass + 1,
            p.passes,
            if p.shooting { "shooting" } else { "gathering" }
        ),
    };
    format!(
        "{passes} ({} paths a pass); {} paths shot, {} photons stored",
        p.photons_per_pass, p.emitted, p.stored
    )
}

/// The status table's error cell: `±6.93% 1.25e-3` (the 95% half-width, then the
/// relMSE), with `≥` when it is a lower bound.
fn short_estimate(e: &ErrorEstimate) -> String {
    let bound = if e.unknown > 0 { "≥" } else { "" };
    format!("{bound}±{:.2}% {:.2e}", 100.0 * e.rel_error_95(), e.rel_mse)
}

/// The per-node table.
pub(crate) fn format_nodes(r: &StatusReport) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:>4}  {:<16} {:<28} {:>5} {:>6} {:>13} {:>8} {:>10}  STATE",
        "NODE", "NAME", "CPU", "CORES", "LOAD", "FREE/TOTAL GB", "BUCKETS", "Msamples/s"
    );
    for n in &r.nodes {
        let _ = writeln!(
            s,
            "{:>4}  {:<16} {:<28} {:>5} {:>5.0}% {:>6.1}/{:<6.1} {:>8} {:>10.3}  {}",
            n.id,
            escape_cut(&n.name, 16),
            escape_cut(&n.cpu_model, 28),
            format!("{}/{}", n.threads, n.cores),
            n.cpu_percent,
            n.free_memory as f64 / 1e9,
            n.total_memory as f64 / 1e9,
            n.buckets_done,
            n.samples_per_sec / 1e6,
            match n.state {
                NodeState::Awake => "awake",
                NodeState::Offline => "offline",
                NodeState::Lost => "lost",
            }
        );
    }
    s
}

pub(crate) fn cancel(args: CancelArgs) -> anyhow::Result<()> {
    runtime()?.block_on(async {
        let mut client = args.master.connect().await?;
        match client
            .request(ClientToMaster::Cancel { job: args.job })
            .await?
        {
            MasterToClient::Cancelled { job, state } => {
                println!("job {job}: {}", state_word(state));
                Ok(())
            }
            MasterToClient::Error { message } => bail!("{message}"),
            other => bail!("unexpected reply {other:?}"),
        }
    })
}

pub(crate) fn fetch(args: FetchArgs) -> anyhow::Result<()> {
    runtime()?.block_on(async {
        let mut client = args.master.connect().await?;
        fetch_to(&mut client, args.job, &args.output).await
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resolution_parses_and_refuses_nonsense() {
        assert_eq!(parse_resolution("640x480"), Ok((640, 480)));
        assert!(
            parse_resolution("640")
                .unwrap_err()
                .contains("expected WxH")
        );
        assert!(parse_resolution("0x5").is_err());
    }

    fn job(estimated_error: Option<ErrorEstimate>) -> JobStatus {
        JobStatus {
            id: JobId(7),
            name: "cornell-box.pbrt".into(),
            state: JobState::Done,
            progress: 1.0,
            priority: 0,
            split: Split::Tiles,
            width: 16,
            height: 16,
            spp: 8,
            buckets: 4,
            buckets_done: 4,
            samples_done: 2048,
            samples_total: 2048,
            reassigned: 0,
            duplicates: 0,
            samples_per_sec: 1.5e6,
            elapsed_s: 12.345,
            error: None,
            asset_bytes_sent: 0,
            started_s: Some(1.0),
            finished_s: Some(11.5),
            estimated_error,
            adaptive: None,
            recovery: None,
            photons: None,
        }
    }

    #[test]
    fn status_prints_what_peers_said_escaped_and_a_silent_node_as_lost() {
        let node = rayfarm_protocol::NodeStatus {
            id: rayfarm_protocol::WorkerId(3),
            name: "w\u{1b}[2J\nINFO forged".into(),
            host: "h".into(),
            cpu_model: "\u{1b}]0;title\u{7}cpu".into(),
            cores: 8,
            threads: 8,
            frequency_mhz: 0,
            os: "os".into(),
            cpu_percent: 0.0,
            total_memory: 0,
            free_memory: 0,
            state: NodeState::Lost,
            buckets_done: 0,
            samples_done: 0,
            samples_per_sec: 0.0,
            leases: 0,
        };
        let report = StatusReport {
            refusing: Some("cannot write: \u{1b}[2J".into()),
            jobs: vec![JobStatus {
                name: "job\u{9b}31m".into(),
                ..job(None)
            }],
            nodes: vec![node],
        };
        let table = format_status(&report);
        assert!(
            rayfarm_protocol::text::is_safe(&table.replace('\n', "")),
            "{table:?}"
        );
        // The refusal and a blank line, then the jobs' table, a blank line, the nodes'.
        assert_eq!(table.lines().count(), 2 + 2 + 1 + 2, "{table}");
        assert!(table.starts_with("THE MASTER ACCEPTS NO JOB: it cannot write: \\u{1b}[2J\n"));
        let nodes: Vec<&str> = table.lines().skip(5).collect();
        assert!(nodes[1].contains("w\\u{1b}[2J\\nINF…"), "{table}");
        assert!(nodes[1].trim_end().ends_with("lost"), "{table}");
        assert!(table.contains("job\\u{9b}31m"), "{table}");
    }

    #[test]
    fn status_and_wait_print_time_and_estimated_error() {
        let e = ErrorEstimate {
            rel_mse: 1.25e-3,
            pixels: 256,
            unknown: 0,
        };
        let report = StatusReport {
            refusing: None,
            jobs: vec![job(Some(e)), job(None)],
            nodes: vec![],
        };
        let table = format_status(&report);
        let lines: Vec<&str> = table.lines().collect();
        assert!(lines[0].contains("TIME s") && lines[0].contains("EST. ERROR"));
        // 1.96 · sqrt(1.25e-3) = 6.93 %.
        assert!(
            lines[1].contains("12.35") && lines[1].contains("±6.93% 1.25e-3"),
            "{table}"
        );
        assert!(lines[2].trim_end().ends_with('-'), "{table}");
        // Time left: at 1.5 Msamples/s, 1.5 M samples to go take a second.
        let running = JobStatus {
            state: JobState::Running,
            samples_done: 500_000,
            samples_total: 2_000_000,
            ..job(None)
        };
        assert_eq!(time_left(&running), "1");
        assert_eq!(time_left(&job(Some(e))), "-", "a done job has none");
        let running_table = format_status(&StatusReport {
            refusing: None,
            jobs: vec![running],
            nodes: vec![],
        });
        let first = running_table.lines().nth(1).unwrap();
        let at = first.find("12.35").unwrap() + "12.35".len();
        assert_eq!(
            first[at..].split_whitespace().next(),
            Some("1"),
            "{running_table}"
        );
        let photon = StatusReport {
            refusing: None,
            jobs: vec![JobStatus {
                photons: Some(rayfarm_protocol::PhotonProgress {
                    pass: 2,
                    passes: 16,
                    shooting: true,
                    photons_per_pass: 20_000,
                    emitted: 40_000,
                    stored: 81_234,
                }),
                state: JobState::Running,
                ..job(None)
            }],
            nodes: vec![],
        };
        let photon_table = format_status(&photon);
        assert!(
            photon_table.lines().nth(2).unwrap().trim()
                == "photon pass 3 of 16, shooting (20000 paths a pass); 40000 paths shot, 81234 photons stored",
            "{photon_table}"
        );
        let p = photon.jobs[0].photons.unwrap();
        assert_eq!(
            photon_words(&p, JobState::Done),
            "16 photon passes done (20000 paths a pass); 40000 paths shot, 81234 photons stored"
        );
        assert!(
            photon_words(&p, JobState::Cancelled).starts_with("photon pass 3 of 16, cancelled ("),
            "{}",
            photon_words(&p, JobState::Cancelled)
        );
        // The columns line up under their heads.
        let at = |line: &str, word: &str| line.find(word).unwrap_or(usize::MAX);
        assert_eq!(at(lines[1], "cornell-box"), at(lines[0], "NAME"), "{table}");
        assert_eq!(at(lines[1], "done"), at(lines[0], "STATE"), "{table}");
        assert!(lines[1].starts_with("   7  cornell-box"), "{table}");

        let line = finished_line(&job(Some(e)));
        assert!(
            line.contains("done in 12.35 s (10.50 s rendering)"),
            "{line}"
        );
        assert!(line.contains("relMSE 1.250e-3, ±6.93%"), "{line}");
        let bound = describe_estimate(&ErrorEstimate { unknown: 3, ..e });
        assert!(bound.contains("lower bound: 3 of 256 pixels"), "{bound}");
        assert!(finished_line(&job(None)).contains("no error estimate"));
    }
}
