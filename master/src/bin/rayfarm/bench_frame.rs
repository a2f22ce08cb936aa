//! `rayfarm bench frame`: one large frame on a loopback farm, with the master's memory
//! measured: a master and workers as their own processes (the binaries beside this one),
//! the scene submitted, rendered and fetched with `rayfarm submit --wait`, the master's
//! resident memory sampled throughout (`VmRSS`, and its peak `VmHWM` at the end), then the
//! same frame rendered locally and the two EXRs compared channel by channel, bit for bit.
//! Figures only; it asserts nothing. Writes under `target/bench/frame/` (or `--dir`).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};

#[derive(clap::Args)]
pub(crate) struct Args {
    /// The scene.
    #[arg(long, default_value = "scenes/cornell-box.pbrt")]
    scene: PathBuf,
    /// Frame size.
    #[arg(long, default_value = "7680x4320", value_parser = crate::remote::parse_resolution)]
    resolution: (u32, u32),
    /// Samples per pixel.
    #[arg(long, default_value_t = 1)]
    spp: u32,
    /// Workers, each its own process.
    #[arg(long, default_value_t = 2)]
    workers: u32,
    /// Render threads per worker (and of the local render, in all).
    #[arg(long, default_value_t = 1)]
    threads: u32,
    /// Where the data dir, caches and images go.
    #[arg(long, default_value = "target/bench/frame")]
    dir: PathBuf,
    /// The master's peak resident memory this benchmark aims under, MiB.
    #[arg(long, default_value_t = 2048)]
    target_mib: u64,
}

/// A process's resident set and its peak, in bytes, from `/proc/PID/status`.
fn memory(pid: u32) -> Option<(u64, u64)> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let kib = |key: &str| -> Option<u64> {
        let line = text.lines().find(|l| l.starts_with(key))?;
        line.split_whitespace().nth(1)?.parse().ok()
    };
    Some((kib("VmRSS:")? * 1024, kib("VmHWM:")? * 1024))
}

/// Samples a process's resident memory every 50 ms; the largest seen.
struct Sampler {
    peak: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Sampler {
    fn start(pid: u32) -> Self {
        let peak = Arc::new(AtomicU64::new(0));
        let stop = Arc::new(AtomicBool::new(false));
        let (p, s) = (peak.clone(), stop.clone());
        let thread = std::thread::spawn(move || {
            while !s.load(Ordering::Relaxed) {
                if let Some((rss, _)) = memory(pid) {
                    p.fetch_max(rss, Ordering::Relaxed);
                }
                std::thread::sleep(Duration::from_millis(50));
            }
        });
        Self {
            peak,
            stop,
            thread: Some(thread),
        }
    }

    fn finish(mut self) -> u64 {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        self.peak.load(Ordering::Relaxed)
    }
}

/// Kills the farm's processes when dropped.
struct Farm(Vec<Child>);

impl Drop for Farm {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn wait_for(path: &Path) -> anyhow::Result<()> {
    let end = Instant::now() + Duration::from_secs(30);
    while !path.exists() {
        if Instant::now() > end {
            bail!("{} did not appear", path.display());
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok(())
}

/// The CPU's family and model, as `/proc/cpuinfo` gives them (ratios measured on one
/// host are not another's).
fn host() -> String {
    let text = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let field = |k: &str| {
        text.lines()
            .find(|l| l.starts_with(k))
            .and_then(|l| l.split(':').nth(1))
            .map_or("?".to_string(), |v| v.trim().to_string())
    };
    format!(
        "{} (family {}, model {})",
        field("model name"),
        field("cpu family"),
        field("model\t")
    )
}

fn mib(b: u64) -> f64 {
    b as f64 / (1 << 20) as f64
}

/// The EXR channels that depend only on the film's sums (times differ run to run).
const CHANNELS: [&str; 8] = [
    "R",
    "G",
    "B",
    "A",
    "variance.R",
    "variance.G",
    "variance.B",
    "spp",
];

/// The first channel and pixel where `a` and `b` differ, if any.
fn first_difference(a: &Path, b: &Path) -> anyhow::Result<Option<String>> {
    for ch in CHANNELS {
        let (w1, h1, x) = rayfarm_core::image::read_exr_channel(a, ch)?;
        let (w2, h2, y) = rayfarm_core::image::read_exr_channel(b, ch)?;
        if (w1, h1) != (w2, h2) {
            return Ok(Some(format!("{ch}: {w1}x{h1} against {w2}x{h2}")));
        }
        if let Some(i) = x
            .iter()
            .zip(&y)
            .position(|(p, q)| p.to_bits() != q.to_bits())
        {
            let w = w1 as usize;
            return Ok(Some(format!(
                "{ch} at ({}, {}): {} against {}",
                i % w,
                i / w,
                x[i],
                y[i]
            )));
        }
    }
    Ok(None)
}

pub(crate) fn run(args: Args) -> anyhow::Result<()> {
    let exe = std::env::current_exe()?;
    let bin = exe.parent().context("the binary's directory")?;
    let (master_bin, worker_bin) = (bin.join("rayfarm-master"), bin.join("rayfarm-worker"));
    for b in [&master_bin, &worker_bin] {
        if !b.exists() {
            bail!(
                "{} is missing: build it (cargo build --release -p rayfarm-master -p rayfarm-worker)",
                b.display()
            );
        }
    }
    let _ = std::fs::remove_dir_all(&args.dir);
    std::fs::create_dir_all(&args.dir)?;
    let data = args.dir.join("data");
    let port = std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    let addr = format!("127.0.0.1:{port}");
    let quiet = || (Stdio::null(), Stdio::null());
    let (o, e) = quiet();
    let master = Command::new(&master_bin)
        .args(["--listen", &addr, "--data-dir"])
        .arg(&data)
        .stdout(o)
        .stderr(e)
        .spawn()?;
    let pid = master.id();
    let mut farm = Farm(vec![master]);
    wait_for(&data.join("worker.key"))?;
    wait_for(&data.join("client.key"))?;
    let idle = memory(pid).map_or(0, |m| m.0);
    for i in 0..args.workers {
        let (o, e) = quiet();
        farm.0.push(
            Command::new(&worker_bin)
                .args(["--master", &addr, "--threads", &args.threads.to_string()])
                .args(["--name", &format!("w{i}"), "--cache-dir"])
                .arg(args.dir.join(format!("cache{i}")))
                .env("RAYFARM_KEY_FILE", data.join("worker.key"))
                .stdout(o)
                .stderr(e)
                .spawn()?,
        );
    }
    // Let them register, so that the job is cut for them.
    std::thread::sleep(Duration::from_secs(2));
    let (w, h) = args.resolution;
    let res = format!("{w}x{h}");
    let farm_exr = args.dir.join("farm.exr");
    let sampler = Sampler::start(pid);
    let start = Instant::now();
    let status = Command::new(&exe)
        .arg("submit")
        .arg(&args.scene)
        .args([
            "--resolution",
            &res,
            "--spp",
            &args.spp.to_string(),
            "--master",
            &addr,
        ])
        .args(["--wait", "-o"])
        .arg(&farm_exr)
        .env("RAYFARM_KEY_FILE", data.join("client.key"))
        .stdout(Stdio::null())
        .status()?;
    let farm_s = start.elapsed().as_secs_f64();
    let rss_max = sampler.finish();
    let peak = memory(pid).map_or(0, |m| m.1);
    drop(farm);
    if !status.success() {
        bail!("the farm's job failed ({status})");
    }
    let local_exr = args.dir.join("local.exr");
    let start = Instant::now();
    let status = Command::new(&exe)
        .arg("render")
        .arg(&args.scene)
        .args(["--resolution", &res, "--spp", &args.spp.to_string()])
        .args([
            "--threads",
            &(args.workers * args.threads).to_string(),
            "-o",
        ])
        .arg(&local_exr)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()?;
    let local_s = start.elapsed().as_secs_f64();
    if !status.success() {
        bail!("the local render failed ({status})");
    }
    let same = first_difference(&farm_exr, &local_exr)?;
    let host = host();
    let film = w as u64 * h as u64 * std::mem::size_of::<rayfarm_core::PixelSums>() as u64;
    println!(
        "{} {w}x{h} at {} spp, {} workers x {} threads, loopback; host {host}",
        args.scene.display(),
        args.spp,
        args.workers,
        args.threads
    );
    println!("  master idle            {:>8.0} MiB resident", mib(idle));
    println!(
        "  master peak (VmHWM)    {:>8.0} MiB over submit, render and fetch ({:.1} s); its \
         largest sample {:.0} MiB",
        mib(peak),
        farm_s,
        mib(rss_max)
    );
    println!(
        "  one whole film         {:>8.0} MiB ({} bytes a pixel): the peak is {:.2} of it",
        mib(film),
        std::mem::size_of::<rayfarm_core::PixelSums>(),
        peak as f64 / film as f64
    );
    println!(
        "  target                 {:>8} MiB: {}",
        args.target_mib,
        if peak <= args.target_mib << 20 {
            "met"
        } else {
            "NOT met"
        }
    );
    println!("  local render           {local_s:>8.1} s");
    match same {
        None => println!(
            "  farm and local EXRs: bit-identical in {} (time aside)",
            CHANNELS.join(", ")
        ),
        Some(d) => println!("  farm and local EXRs DIFFER: {d}"),
    }
    Ok(())
}
