//! The `rayfarm-worker` command line: settings from flags, `RAYFARM_*` variables and
//! `/etc/rayfarm/worker.toml` (in that order of strength), run until SIGTERM/SIGINT,
//! drain, exit 0. SIGHUP re-reads the file and applies what can change live.
//!
//! Lives in the library so the integration tests can build the very same binary
//! under their own package (cargo gives tests the paths of their own package's bins only).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use clap::Parser;
use serde::{Deserialize, Serialize};

use crate::config::{ConfigError, Key, Kind, Layers};
use crate::manners::{MannersConfig, Schedule};
use crate::notify::{Notice, Notifier};
use crate::{Config, CoreRenderer, LiveSettings, Worker};

/// Where the settings file is looked for when `--config` is not given.
pub const DEFAULT_CONFIG: &str = "/etc/rayfarm/worker.toml";

/// Every setting, as the file, the environment and the flags give it (unset: `None`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, clap::Args)]
#[serde(deny_unknown_fields)]
pub struct Settings {
    /// The master's address, HOST:PORT [env: RAYFARM_MASTER] [default: 127.0.0.1:7878].
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub master: Option<String>,
    /// Render threads [env: RAYFARM_THREADS] [default: one per logical core].
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub threads: Option<usize>,
    /// Name shown in `rayfarm status` [env: RAYFARM_NAME] [default: the host name].
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Asset cache directory [env: RAYFARM_CACHE_DIR] [default: rayfarm-cache].
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cache_dir: Option<PathBuf>,
    /// Percent of the time each render thread may be busy (1–100), so a desktop stays
    /// usable: after each row it sleeps for the rest of its share [env: RAYFARM_CPU_LIMIT]
    /// [default: 100].
    #[arg(long, value_name = "PCT", value_parser = clap::value_parser!(u32).range(1..=100))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cpu_limit: Option<u32>,
    /// Nice level of every thread, 0–19 (higher: the desktop's programs first)
    /// [env: RAYFARM_NICE] [default: unchanged].
    #[arg(long, value_parser = clap::value_parser!(i32).range(0..=19))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub nice: Option<i32>,
    /// Hours of the week it may render, e.g. "mon-fri 18:00-08:00, sat-sun all"
    /// [env: RAYFARM_SCHEDULE] [default: always].
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub schedule: Option<String>,
    /// Pause while other processes use more than PCT percent of the machine's CPU
    /// [env: RAYFARM_BUSY_THRESHOLD] [default: never pause].
    #[arg(long, value_name = "PCT")]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub busy_threshold: Option<f64>,
    /// Seconds the load must stay above the threshold before pausing
    /// [env: RAYFARM_BUSY_SECONDS] [default: 5].
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub busy_seconds: Option<f64>,
    /// Seconds it must stay below half the threshold before resuming
    /// [env: RAYFARM_QUIET_SECONDS] [default: 60].
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub quiet_seconds: Option<f64>,
    /// Decline jobs whose scene would take more than this many MiB (besides never
    /// more than the free memory) [env: RAYFARM_MAX_MEMORY_MIB].
    #[arg(long, value_name = "MIB")]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_memory_mib: Option<u64>,
    /// The master's worker key (`worker.key` in its data dir, which also holds the pin of
    /// the master's TLS certificate); refused when group or others may read it
    /// [env: RAYFARM_KEY_FILE] [default: rayfarm-data/worker.key when it exists].
    #[arg(long, value_name = "PATH")]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub key_file: Option<PathBuf>,
    /// Trust only the master certificate with this SHA-256 fingerprint (the hex digits, or
    /// a file holding them, such as its tls.pin) [env: RAYFARM_TLS_PIN] [default: the key
    /// file's pin].
    #[arg(long, value_name = "PIN|PATH")]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tls_pin: Option<String>,
    /// Speak plain TCP, not TLS, to a master started with --insecure-plaintext: anyone on
    /// the network can read the traffic [env: RAYFARM_INSECURE_PLAINTEXT] [default: false].
    #[arg(long, num_args = 0..=1, default_missing_value = "true")]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub insecure_plaintext: Option<bool>,
    /// Log filter, as RUST_LOG (e.g. "info", "rayfarm_worker=debug")
    /// [env: RAYFARM_LOG] [default: RUST_LOG, else info].
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub log: Option<String>,
}

/// The keys of [`Settings`]: their types for the environment, and which apply live.
pub const KEYS: &[Key] = &[
    key("master", Kind::Str, false),
    key("threads", Kind::Int, false),
    key("name", Kind::Str, false),
    key("cache_dir", Kind::Str, false),
    key("cpu_limit", Kind::Int, false),
    key("nice", Kind::Int, true),
    key("schedule", Kind::Str, true),
    key("busy_threshold", Kind::Float, true),
    key("busy_seconds", Kind::Float, true),
    key("quiet_seconds", Kind::Float, true),
    key("max_memory_mib", Kind::Int, true),
    key("key_file", Kind::Str, false),
    key("tls_pin", Kind::Str, false),
    key("insecure_plaintext", Kind::Bool, false),
    key("log", Kind::Str, true),
];

const fn key(name: &'static str, kind: Kind, live: bool) -> Key {
    Key { name, kind, live }
}

/// The rayfarm worker daemon: renders buckets for a master.
#[derive(Parser)]
#[command(name = "rayfarm-worker", version)]
struct Args {
    /// Settings file (TOML, the keys are the long flags' names with `_`)
    /// [default: /etc/rayfarm/worker.toml if it exists].
    #[arg(long, value_name = "PATH")]
    config: Option<PathBuf>,
    #[command(flatten)]
    settings: Settings,
}

/// The merged settings, resolved into what the daemon runs with.
#[derive(Debug)]
pub struct Resolved {
    /// The daemon's configuration.
    pub config: Config,
    /// The log filter, when a layer sets one.
    pub log: Option<String>,
}

/// Resolves `layers` (defaults for what no layer sets), refusing bad values by where
/// they came from.
pub fn resolve(layers: &Layers) -> Result<Resolved, ConfigError> {
    let s: Settings = layers.settings()?;
    let mut config = Config::new(
        s.master.unwrap_or_else(|| "127.0.0.1:7878".into()),
        s.cache_dir.unwrap_or_else(|| "rayfarm-cache".into()),
    );
    if let Some(t) = s.threads {
        if t == 0 {
            return Err(layers.refuse("threads", "at least 1"));
        }
        config.threads = t;
    }
    config.name = s.name.unwrap_or_default();
    if let Some(c) = s.cpu_limit {
        if !(1..=100).contains(&c) {
            return Err(layers.refuse("cpu_limit", format!("{c}: from 1 to 100 percent")));
        }
        config.cpu_limit = c;
    }
    if let Some(n) = s.nice.filter(|n| !(0..=19).contains(n)) {
        return Err(layers.refuse("nice", format!("{n}: from 0 to 19")));
    }
    let schedule = match &s.schedule {
        Some(text) => Schedule::parse(text).map_err(|e| layers.refuse("schedule", e))?,
        None => Schedule::default(),
    };
    let threshold = match s.busy_threshold {
        Some(t) if !(0.0..=100.0).contains(&t) => {
            return Err(layers.refuse("busy_threshold", format!("{t}: from 0 to 100 percent")));
        }
        t => t.map(|t| (t / 100.0) as f32),
    };
    let seconds = |k: &str, v: Option<f64>, default: u64| match v {
        Some(x) if !(0.0..=1e6).contains(&x) => {
            Err(layers.refuse(k, format!("{x}: from 0 to 1000000 seconds")))
        }
        Some(x) => Ok(Duration::from_secs_f64(x)),
        None => Ok(Duration::from_secs(default)),
    };
    config.live = LiveSettings {
        manners: MannersConfig {
            schedule,
            busy_threshold: threshold,
            busy_for: seconds("busy_seconds", s.busy_seconds, 5)?,
            quiet_for: seconds("quiet_seconds", s.quiet_seconds, 60)?,
        },
        nice: s.nice,
        max_memory: s.max_memory_mib.map(|m| m.saturating_mul(1 << 20)),
    };
    let key_file = s
        .key_file
        .or_else(|| Some(PathBuf::from("rayfarm-data/worker.key")).filter(|p| p.exists()));
    if let Some(path) = key_file {
        let file =
            rayfarm_protocol::KeyFile::load(&path).map_err(|e| layers.refuse("key_file", e))?;
        config.key = Some(file.key);
        config.tls_pin = file.pin;
    }
    config.insecure_plaintext = s.insecure_plaintext.unwrap_or(false);
    if let Some(pin) = &s.tls_pin {
        if config.insecure_plaintext {
            return Err(layers.refuse("tls_pin", "given with insecure_plaintext: choose one"));
        }
        let pin =
            rayfarm_protocol::tls::Pin::from_arg(pin).map_err(|e| layers.refuse("tls_pin", e))?;
        config.tls_pin = Some(pin);
    }
    if let Some(l) = &s.log {
        tracing_subscriber::EnvFilter::try_new(l).map_err(|e| layers.refuse("log", e))?;
    }
    Ok(Resolved { config, log: s.log })
}

/// Changes the log filter of a running daemon.
pub type LogReload = Box<dyn Fn(&str) -> Result<(), String> + Send + Sync>;

/// Logs to stderr with `filter` (else `RUST_LOG`, else `info`); returns how to change
/// the filter later (SIGHUP). Shared with the master's binaries.
pub fn init_logging(filter: Option<&str>) -> LogReload {
    use tracing_subscriber::prelude::*;
    use tracing_subscriber::{EnvFilter, reload};
    let initial = filter
        .and_then(|f| EnvFilter::try_new(f).ok())
        .or_else(|| EnvFilter::try_from_default_env().ok())
        .unwrap_or_else(|| EnvFilter::new("info"));
    let (layer, handle) = reload::Layer::new(initial);
    tracing_subscriber::registry()
        .with(layer)
        .with(
            tracing_subscriber::fmt::layer()
                .with_writer(std::io::stderr)
                // Colours for a person at a terminal, plain text for the journal.
                .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr())),
        )
        .init();
    Box::new(move |f: &str| {
        let filter = EnvFilter::try_new(f).map_err(|e| e.to_string())?;
        handle.reload(filter).map_err(|e| e.to_string())
    })
}

/// Reads every layer for a daemon: flags, `std::env`, and `--config` or `default`.
pub fn read_layers<T: serde::de::DeserializeOwned>(
    keys: &'static [Key],
    flags: &impl Serialize,
    config: Option<&Path>,
    default: &str,
) -> Result<Layers, ConfigError> {
    Layers::read::<T>(keys, flags, config, Path::new(default), |k| {
        std::env::var(k).ok()
    })
}

/// `rayfarm-worker`'s `main`.
#[tokio::main]
pub async fn main() -> std::process::ExitCode {
    let args = Args::parse();
    let fail = |e: &dyn std::fmt::Display| {
        eprintln!("rayfarm-worker: {e}");
        std::process::ExitCode::FAILURE
    };
    let layers =
        match read_layers::<Settings>(KEYS, &args.settings, args.config.as_deref(), DEFAULT_CONFIG)
        {
            Ok(l) => l,
            Err(e) => return fail(&e),
        };
    let Resolved { mut config, log } = match resolve(&layers) {
        Ok(r) => r,
        Err(e) => return fail(&e),
    };
    let set_log = init_logging(log.as_deref());
    if let Some(p) = layers.path() {
        tracing::info!(config = %p.display(), "settings read");
    }
    config.notify = Notifier::from_env();
    let notify = config.notify.clone();
    let worker = Worker::new(config, Arc::new(CoreRenderer));
    let live = worker.live();
    #[cfg(unix)]
    tokio::spawn(reload_on_sighup::<Settings, _>(
        layers,
        notify,
        resolve,
        move |r, changed| {
            live.send_replace(r.config.live);
            apply_log(&set_log, r.log.as_deref(), changed);
        },
    ));
    match worker.run(shutdown_signal()).await {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => fail(&e),
    }
}

/// On each SIGHUP: RELOADING=1, re-read the file (checked as `T`), `resolve` the
/// layers and `apply` the result with the live keys that changed, log those and the
/// ones that need a restart, READY=1. A file that no longer parses or resolves changes
/// nothing. Shared with the master.
#[cfg(unix)]
pub async fn reload_on_sighup<T: serde::de::DeserializeOwned, R>(
    mut layers: Layers,
    notify: Notifier,
    resolve: impl Fn(&Layers) -> Result<R, ConfigError>,
    mut apply: impl FnMut(R, &[&'static str]),
) {
    use tokio::signal::unix::{SignalKind, signal};
    let Ok(mut hup) = signal(SignalKind::hangup()) else {
        tracing::warn!("cannot install the SIGHUP handler: no live reloads");
        return;
    };
    while hup.recv().await.is_some() {
        notify.tell(&[Notice::Reloading]);
        let before = layers.merged();
        match layers.reread_file::<T>().and_then(|()| resolve(&layers)) {
            Err(e) => tracing::error!("reload refused, settings unchanged: {e}"),
            Ok(r) => {
                let (changed, restart) = layers.changes(&before, &layers.merged());
                apply(r, &changed);
                if changed.is_empty() && restart.is_empty() {
                    tracing::info!("reloaded: nothing changed");
                } else {
                    tracing::info!(?changed, needs_restart = ?restart, "reloaded");
                }
            }
        }
        notify.tell(&[Notice::Ready]);
    }
}

/// Applies a reloaded log filter when `log` changed (back to `info` when unset).
pub fn apply_log(set_log: &LogReload, log: Option<&str>, changed: &[&str]) {
    if changed.contains(&"log") {
        let f = log.unwrap_or("info");
        if let Err(e) = set_log(f) {
            tracing::error!("log filter {f:?}: {e}");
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
    use std::collections::HashMap;

    fn parse(args: &[&str]) -> Result<Args, clap::Error> {
        Args::try_parse_from([&["rayfarm-worker"], args].concat())
    }

    fn layers(args: &[&str], file: &str, env: &[(&str, &str)]) -> Result<Layers, ConfigError> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("worker.toml");
        std::fs::write(&path, file).unwrap();
        let env: HashMap<String, String> = env
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        let a = parse(args).unwrap();
        Layers::read::<Settings>(KEYS, &a.settings, Some(&path), Path::new("/x"), |k| {
            env.get(k).cloned()
        })
    }

    #[test]
    fn cpu_limit_defaults_to_100_and_refuses_values_outside_1_to_100() {
        let r = resolve(&layers(&[], "", &[]).unwrap()).unwrap();
        assert_eq!(r.config.cpu_limit, 100);
        assert_eq!(
            parse(&["--cpu-limit", "25"]).unwrap().settings.cpu_limit,
            Some(25)
        );
        for bad in ["0", "101", "-5", "half"] {
            let arg = format!("--cpu-limit={bad}");
            let err = parse(&[&arg]).err().expect(bad).to_string();
            assert!(err.contains("--cpu-limit"), "{bad}: {err}");
        }
        // The file and the environment are held to the same range, and named.
        let err = resolve(&layers(&[], "cpu_limit = 150\n", &[]).unwrap()).unwrap_err();
        assert!(
            err.to_string().contains("worker.toml:1: key `cpu_limit`"),
            "{err}"
        );
        let err = resolve(&layers(&[], "", &[("RAYFARM_CPU_LIMIT", "0")]).unwrap()).unwrap_err();
        assert!(err.to_string().starts_with("RAYFARM_CPU_LIMIT"), "{err}");
    }

    #[test]
    fn every_setting_has_a_key_a_flag_and_a_variable_and_the_strongest_layer_wins() {
        // The key table and the struct agree: every key deserializes by its kind.
        let names: Vec<&str> = KEYS.iter().map(|k| k.name).collect();
        let full = toml::Table::try_from(Settings {
            master: Some("m:1".into()),
            threads: Some(1),
            name: Some("n".into()),
            cache_dir: Some("c".into()),
            cpu_limit: Some(1),
            nice: Some(1),
            schedule: Some("always".into()),
            busy_threshold: Some(1.0),
            busy_seconds: Some(1.0),
            quiet_seconds: Some(1.0),
            max_memory_mib: Some(1),
            key_file: Some("k".into()),
            tls_pin: Some("p".into()),
            insecure_plaintext: Some(true),
            log: Some("info".into()),
        })
        .unwrap();
        let mut keys: Vec<&str> = full.keys().map(String::as_str).collect();
        keys.sort();
        let mut sorted = names.clone();
        sorted.sort();
        assert_eq!(keys, sorted);
        let l = layers(
            &["--threads", "3", "--schedule", "sat-sun all"],
            "threads = 2\nname = \"file\"\nmaster = \"file:1\"\nnice = 5\n",
            &[("RAYFARM_THREADS", "9"), ("RAYFARM_MASTER", "env:1")],
        )
        .unwrap();
        let r = resolve(&l).unwrap();
        assert_eq!(r.config.threads, 3, "flag over env over file");
        assert_eq!(r.config.master, "env:1", "env over file");
        assert_eq!(r.config.name, "file");
        assert_eq!(r.config.live.nice, Some(5));
        assert!(
            !r.config.live.manners.schedule.allows(0),
            "Monday is not sat-sun"
        );
        assert_eq!(r.config.live.manners.busy_threshold, None);
        assert_eq!(
            r.config.cache_dir,
            PathBuf::from("rayfarm-cache"),
            "default"
        );
    }

    #[test]
    fn the_key_file_gives_key_and_pin_and_a_shared_one_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("worker.key");
        let pin = rayfarm_protocol::tls::Pin::of(b"a certificate");
        let file = rayfarm_protocol::KeyFile {
            key: rayfarm_protocol::Key::generate().unwrap(),
            pin: Some(pin),
        };
        rayfarm_protocol::private::write(&path, file.to_text()).unwrap();
        let flag = format!("--key-file={}", path.display());
        let r = resolve(&layers(&[&flag], "", &[]).unwrap()).unwrap();
        assert_eq!(
            (r.config.key, r.config.tls_pin),
            (Some(file.key), Some(pin))
        );
        assert!(!r.config.insecure_plaintext, "TLS by default");
        let other = rayfarm_protocol::tls::Pin::of(b"another");
        let r = resolve(&layers(&[&flag, &format!("--tls-pin={other}")], "", &[]).unwrap());
        assert_eq!(r.unwrap().config.tls_pin, Some(other), "--tls-pin wins");
        let r = resolve(&layers(&[&flag], "", &[("RAYFARM_INSECURE_PLAINTEXT", "true")]).unwrap());
        assert!(r.unwrap().config.insecure_plaintext);
        let both = layers(
            &["--insecure-plaintext", &format!("--tls-pin={other}")],
            "",
            &[],
        );
        let e = resolve(&both.unwrap()).unwrap_err().to_string();
        assert!(e.contains("choose one"), "{e}");
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt as _;
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
            let e = resolve(&layers(&[&flag], "", &[]).unwrap())
                .unwrap_err()
                .to_string();
            let fix = format!("chmod 600 {}", path.display());
            assert!(
                e.starts_with("--key-file") && e.contains("mode 0644") && e.contains(&fix),
                "{e}"
            );
        }
    }

    #[test]
    fn a_bad_schedule_or_threshold_is_refused_naming_its_origin() {
        let err = resolve(&layers(&[], "\nschedule = \"mon 9-5\"\n", &[]).unwrap()).unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("worker.toml:2: key `schedule`") && msg.contains("mon 9-5"),
            "{msg}"
        );
        let err = resolve(&layers(&["--busy-threshold", "150"], "", &[]).unwrap()).unwrap_err();
        assert!(err.to_string().starts_with("--busy-threshold"), "{err}");
        let r =
            resolve(&layers(&[], "busy_threshold = 30.0\nmax_memory_mib = 512\n", &[]).unwrap())
                .unwrap();
        assert_eq!(r.config.live.manners.busy_threshold, Some(0.3));
        assert_eq!(r.config.live.max_memory, Some(512 << 20));
    }
}
