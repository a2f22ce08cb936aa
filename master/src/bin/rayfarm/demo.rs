//! `rayfarm demo [--workers N]`: a master and N workers on loopback render our Cornell
//! box to demo.exr / demo.png and print the per-node table. The master makes its keys and
//! TLS certificate in demo-data/ as it would anywhere; the workers and the client are
//! handed the keys and the certificate's pin.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use anyhow::Context;
use rayfarm_master::client::Client;
use rayfarm_master::{Config, Master};
use rayfarm_protocol::{ClientToMaster, MasterToClient, Role, Split};
use rayfarm_worker::{CoreRenderer, Worker};

use crate::remote;

/// Arguments of `rayfarm demo`.
#[derive(clap::Args)]
pub(crate) struct Args {
    /// Workers to start (default: one per core), each with one render thread.
    #[arg(long)]
    workers: Option<usize>,
    /// The scene (default: scenes/cornell-box.pbrt).
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Samples per pixel (overrides the scene).
    #[arg(long)]
    spp: Option<u32>,
    /// Resolution WxH (overrides the scene).
    #[arg(long, value_parser = remote::parse_resolution)]
    resolution: Option<(u32, u32)>,
    /// How to cut the image into buckets: pixels, samples, tiles, or auto (the master
    /// chooses split and bucket count).
    #[arg(long, default_value = "auto")]
    split: Split,
    /// Output EXR (a PNG goes beside it).
    #[arg(short = 'o', long, default_value = "demo.exr")]
    output: PathBuf,
}

fn default_scene() -> PathBuf {
    let here = PathBuf::from("scenes/cornell-box.pbrt");
    if here.exists() {
        return here;
    }
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenes/cornell-box.pbrt"
    ))
}

pub(crate) fn run(args: Args) -> anyhow::Result<()> {
    let workers = args
        .workers
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let scene = args.scene.unwrap_or_else(default_scene);
    let sub = remote::load_submission(&scene, args.spp, args.resolution, None, args.split, 0, 0)?;
    let rt = tokio::runtime::Runtime::new()?;
    rt.block_on(async move {
        let master = Master::new(Config::new("demo-data"))?;
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
        let addr = listener.local_addr()?.to_string();
        let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
        let server = {
            let master = master.clone();
            tokio::spawn(async move {
                master
                    .run(listener, async {
                        let _ = stop_rx.await;
                    })
                    .await
            })
        };
        let started = Instant::now();
        let mut drains = Vec::new();
        let mut handles = Vec::new();
        for i in 0..workers {
            let mut cfg = rayfarm_worker::Config::new(addr.clone(), "demo-data/cache");
            cfg.threads = 1;
            cfg.name = format!("demo-{}", i + 1);
            cfg.key = Some(master.key(Role::Worker));
            cfg.tls_pin = master.tls_pin();
            let (tx, rx) = tokio::sync::oneshot::channel::<()>();
            drains.push(tx);
            let w = Worker::new(cfg, Arc::new(CoreRenderer));
            handles.push(tokio::spawn(w.run(async {
                let _ = rx.await;
            })));
        }
        let mut client =
            Client::connect_with(&addr, &master.key(Role::Client), master.tls_pin()).await?;
        let job = match client
            .request(ClientToMaster::Submit(Box::new(sub)))
            .await?
        {
            MasterToClient::Submitted { job } => job,
            MasterToClient::Error { message } => anyhow::bail!("{}: {message}", scene.display()),
            other => anyhow::bail!("unexpected reply {other:?}"),
        };
        eprintln!(
            "job {job}: {} on {workers} workers at {addr}",
            scene.display()
        );
        remote::wait_with_progress(&mut client, job).await?;
        let wall = started.elapsed();
        remote::fetch_to(&mut client, job, &args.output).await?;
        let report = remote::status(&mut client).await?;
        print!("{}", remote::format_nodes(&report));
        if let Some(j) = report.jobs.iter().find(|j| j.id == job) {
            println!(
                "job {job}: {}x{} at {} spp, {} buckets ({} split), {:.2} s, {:.3} Msamples/s",
                j.width,
                j.height,
                j.spp,
                j.buckets,
                j.split,
                wall.as_secs_f64(),
                j.samples_per_sec / 1e6
            );
        }
        for d in drains {
            let _ = d.send(());
        }
        for h in handles {
            h.await.context("worker task")??;
        }
        let _ = stop_tx.send(());
        server.await.context("master task")??;
        Ok(())
    })
}
