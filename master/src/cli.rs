//! The `rayfarm-master` command line: parse, bind, run until Ctrl-C or SIGTERM.
//!
//! Lives in the library so the integration tests can build the very same binary
//! under their own package.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;

use crate::{Config, Master};

/// The rayfarm master daemon: queues scenes and schedules buckets on workers.
#[derive(Parser)]
#[command(name = "rayfarm-master", version)]
struct Args {
    /// Address to listen on for workers and clients.
    #[arg(long, default_value = "0.0.0.0:7878")]
    listen: String,
    /// Directory for finished images (JOB.exr, JOB.png).
    #[arg(long, default_value = "rayfarm-data")]
    data_dir: PathBuf,
    /// Worker heartbeat interval in milliseconds; leases expire after three missed.
    #[arg(long, default_value_t = 2000)]
    heartbeat_ms: u64,
    /// Scheduling policy: notail (keeps every node busy to the last bucket: cost order,
    /// speed-aware assignment, splitting, endgame copies) or fcfs (first come, first served).
    #[arg(long, default_value = "notail", value_parser = clap::builder::PossibleValuesParser::new(crate::scheduler::POLICIES))]
    policy: String,
    /// Serve TLS only (for links that leave the office LAN): a self-signed certificate is
    /// made in the data dir, and peers pin its fingerprint (tls.pin there) with --tls-pin.
    #[arg(long)]
    tls: bool,
}

/// Logs to stderr, filtered by `RUST_LOG` (default `info`); shared by the master package's binaries.
pub fn init_logging() {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
}

/// `rayfarm-master`'s `main`.
#[tokio::main]
pub async fn main() -> ExitCode {
    init_logging();
    let args = Args::parse();
    let mut config = Config::new(&args.data_dir);
    config.heartbeat = std::time::Duration::from_millis(args.heartbeat_ms.max(50));
    config.policy = args.policy;
    config.tls = args.tls;
    let master = match Master::new(config) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("rayfarm-master: data dir {}: {e}", args.data_dir.display());
            return ExitCode::FAILURE;
        }
    };
    let listener = match tokio::net::TcpListener::bind(&args.listen).await {
        Ok(l) => l,
        Err(e) => {
            eprintln!("rayfarm-master: listening on {}: {e}", args.listen);
            return ExitCode::FAILURE;
        }
    };
    if let Ok(addr) = listener.local_addr() {
        // Tests and scripts read this line to learn a port-0 address.
        eprintln!("rayfarm-master listening on {addr}");
        eprintln!(
            "keys for workers and clients: {} and {}",
            master.key_file(rayfarm_protocol::Role::Worker).display(),
            master.key_file(rayfarm_protocol::Role::Client).display()
        );
        if let Some(pin) = master.tls_pin() {
            eprintln!("TLS on; peers pin --tls-pin {pin}");
        }
    }
    match master.run(listener, shutdown_signal()).await {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rayfarm-master: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Ctrl-C or SIGTERM.
async fn shutdown_signal() {
    #[cfg(unix)]
    {
        let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
            .expect("installing the SIGTERM handler");
        tokio::select! {
            _ = tokio::signal::ctrl_c() => {}
            _ = term.recv() => {}
        }
    }
    #[cfg(not(unix))]
    let _ = tokio::signal::ctrl_c().await;
}
