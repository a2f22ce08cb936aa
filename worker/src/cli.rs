//! The `rayfarm-worker` command line: parse, run until SIGTERM/SIGINT, drain, exit 0.
//!
//! Lives in the library so the integration tests can build the very same binary
//! under their own package (cargo gives tests the paths of their own package's bins only).

use std::path::PathBuf;
use std::sync::Arc;

use crate::{Config, CoreRenderer, Worker};
use clap::Parser;

/// The rayfarm worker daemon: renders buckets for a master.
#[derive(Parser)]
#[command(name = "rayfarm-worker", version)]
struct Args {
    /// The master's address.
    #[arg(long, env = "RAYFARM_MASTER", default_value = "127.0.0.1:7878")]
    master: String,
    /// Render threads (default: one per logical core).
    #[arg(long)]
    threads: Option<usize>,
    /// Name shown in `rayfarm status` (default: the host name).
    #[arg(long, default_value = "")]
    name: String,
    /// Asset cache directory.
    #[arg(long, default_value = "rayfarm-cache")]
    cache_dir: PathBuf,
    /// Percent of the time each render thread may be busy (1–100), so a desktop stays
    /// usable: after each row it sleeps for the rest of its share.
    #[arg(long, value_name = "PCT", default_value_t = 100,
          value_parser = clap::value_parser!(u32).range(1..=100))]
    cpu_limit: u32,
    /// The master's worker key (`worker.key` in its data dir; default: that file under
    /// ./rayfarm-data when it exists).
    #[arg(long, env = "RAYFARM_KEY_FILE", value_name = "PATH")]
    key_file: Option<PathBuf>,
    /// Speak TLS to a master started with --tls, trusting only the certificate with this
    /// SHA-256 fingerprint: the hex digits, or a file holding them (its tls.pin).
    #[arg(long, env = "RAYFARM_TLS_PIN", value_name = "PIN|PATH",
          value_parser = rayfarm_protocol::tls::Pin::from_arg)]
    tls_pin: Option<rayfarm_protocol::tls::Pin>,
}

/// `rayfarm-worker`'s `main`.
#[tokio::main]
pub async fn main() -> std::process::ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    let args = Args::parse();
    let mut config = Config::new(args.master, args.cache_dir);
    if let Some(t) = args.threads {
        config.threads = t.max(1);
    }
    config.name = args.name;
    config.cpu_limit = args.cpu_limit;
    config.tls_pin = args.tls_pin;
    let key_file = args
        .key_file
        .or_else(|| Some(PathBuf::from("rayfarm-data/worker.key")).filter(|p| p.exists()));
    if let Some(path) = key_file {
        match rayfarm_protocol::Key::load(&path) {
            Ok(k) => config.key = Some(k),
            Err(e) => {
                eprintln!("rayfarm-worker: {e}");
                return std::process::ExitCode::FAILURE;
            }
        }
    }
    match Worker::new(config, Arc::new(CoreRenderer))
        .run(shutdown_signal())
        .await
    {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rayfarm-worker: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// SIGINT or SIGTERM.
async fn shutdown_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        let mut term = signal(SignalKind::terminate()).expect("installing the SIGTERM handler");
        let mut int = signal(SignalKind::interrupt()).expect("installing the SIGINT handler");
        tokio::select! {
            _ = term.recv() => {}
            _ = int.recv() => {}
        }
    }
    #[cfg(not(unix))]
    let _ = tokio::signal::ctrl_c().await;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_limit_defaults_to_100_and_refuses_values_outside_1_to_100() {
        let parse = |args: &[&str]| Args::try_parse_from([&["rayfarm-worker"], args].concat());
        assert_eq!(parse(&[]).unwrap().cpu_limit, 100);
        assert_eq!(parse(&["--cpu-limit", "25"]).unwrap().cpu_limit, 25);
        for bad in ["0", "101", "-5", "half"] {
            let arg = format!("--cpu-limit={bad}");
            let err = parse(&[&arg]).err().expect(bad).to_string();
            assert!(err.contains("--cpu-limit"), "{bad}: {err}");
        }
    }
}
