//! The `rayfarm-master` command line: settings (flag > `RAYFARM_*` > `/etc/rayfarm/
//! master.toml` > default), bind, tell systemd it is ready, run until Ctrl-C or SIGTERM.
//! SIGHUP re-reads the file: the log filter changes at once, the rest at a restart.
//!
//! Lives in the library so the integration tests can build the very same binary
//! under their own package.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use rayfarm_worker::cli::read_layers;
use rayfarm_worker::notify::{Notice, Notifier};

use crate::Master;
use crate::config::{DEFAULT_CONFIG, KEYS, Resolved, Settings, resolve};

/// The rayfarm master daemon: queues scenes and schedules buckets on workers.
#[derive(Parser)]
#[command(name = "rayfarm-master", version)]
struct Args {
    /// Settings file (TOML, the keys are the long flags' names with `_`)
    /// [default: /etc/rayfarm/master.toml if it exists].
    #[arg(long, value_name = "PATH")]
    config: Option<PathBuf>,
    #[command(flatten)]
    settings: Settings,
}

/// Logs to stderr, filtered by `RUST_LOG` (default `info`); shared by the master package's binaries.
pub fn init_logging() {
    let _ = rayfarm_worker::cli::init_logging(None);
}

/// `rayfarm-master`'s `main`.
#[tokio::main]
pub async fn main() -> ExitCode {
    let args = Args::parse();
    let fail = |e: &dyn std::fmt::Display| {
        eprintln!("rayfarm-master: {e}");
        ExitCode::FAILURE
    };
    let layers =
        match read_layers::<Settings>(KEYS, &args.settings, args.config.as_deref(), DEFAULT_CONFIG)
        {
            Ok(l) => l,
            Err(e) => return fail(&e),
        };
    let Resolved {
        config,
        listen,
        log,
    } = match resolve(&layers) {
        Ok(r) => r,
        Err(e) => return fail(&e),
    };
    let set_log = rayfarm_worker::cli::init_logging(log.as_deref());
    let data_dir = config.data_dir.clone();
    let master = match Master::new(config) {
        Ok(m) => m,
        Err(e) => return fail(&format!("data dir {}: {e}", data_dir.display())),
    };
    let listener = match tokio::net::TcpListener::bind(&listen).await {
        Ok(l) => l,
        Err(e) => return fail(&format!("listening on {listen}: {e}")),
    };
    let notify = Notifier::from_env();
    if let Ok(addr) = listener.local_addr() {
        // Tests and scripts read this line to learn a port-0 address.
        eprintln!("rayfarm-master listening on {addr}");
        eprintln!(
            "keys for workers and clients: {} and {}",
            master.key_file(rayfarm_protocol::Role::Worker).display(),
            master.key_file(rayfarm_protocol::Role::Client).display()
        );
        match master.tls_pin() {
            Some(pin) => eprintln!("TLS on, certificate pin {pin} (the key files hold it)"),
            None => eprintln!(
                "TLS off (--insecure-plaintext): anyone on the network can read the traffic"
            ),
        }
        notify.tell(&[
            Notice::Ready,
            Notice::Status(format!("listening on {addr}")),
        ]);
    }
    let _watchdog = notify.watchdog_interval().map(|every| {
        let n = notify.clone();
        tokio::spawn(async move {
            let mut t = tokio::time::interval(every);
            loop {
                t.tick().await;
                n.tell(&[Notice::Watchdog]);
            }
        })
    });
    // Only the log filter changes live; the rest is named as needing a restart.
    #[cfg(unix)]
    tokio::spawn(rayfarm_worker::cli::reload_on_sighup::<Settings, _>(
        layers,
        notify.clone(),
        resolve,
        move |r, changed| rayfarm_worker::cli::apply_log(&set_log, r.log.as_deref(), changed),
    ));
    let stopping = notify.clone();
    let shutdown = async move {
        let signal = shutdown_signal().await;
        tracing::info!(
            signal,
            "stopping: closing connections, flushing the journal"
        );
        stopping.tell(&[Notice::Stopping]);
    };
    match master.run(listener, shutdown).await {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => fail(&e),
    }
}

/// Ctrl-C or SIGTERM; returns which.
async fn shutdown_signal() -> &'static str {
    #[cfg(unix)]
    {
        let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
            .expect("installing the SIGTERM handler");
        tokio::select! {
            _ = tokio::signal::ctrl_c() => "SIGINT",
            _ = term.recv() => "SIGTERM",
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
        "Ctrl-C"
    }
}
