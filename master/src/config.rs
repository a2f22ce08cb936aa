//! The master's settings: `/etc/rayfarm/master.toml`, `RAYFARM_*` variables and flags,
//! flag > environment > file > default (the layering is [`rayfarm_worker::config`]'s).
//!
//! Owns the master's key table and resolving the merged settings into a [`Config`] and
//! a listening address. It must not bind, read signals or start anything (the CLI does).

use std::path::PathBuf;
use std::time::Duration;

use rayfarm_worker::config::{ConfigError, Key, Kind, Layers};
use serde::{Deserialize, Serialize};

use crate::Config;

/// Where the settings file is looked for when `--config` is not given.
pub const DEFAULT_CONFIG: &str = "/etc/rayfarm/master.toml";

/// Every setting, as the file, the environment and the flags give it (unset: `None`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, clap::Args)]
#[serde(deny_unknown_fields)]
pub struct Settings {
    /// Address to listen on for workers and clients [env: RAYFARM_LISTEN]
    /// [default: 0.0.0.0:7878].
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub listen: Option<String>,
    /// Directory for finished images (JOB.exr, JOB.png) [env: RAYFARM_DATA_DIR]
    /// [default: rayfarm-data].
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub data_dir: Option<PathBuf>,
    /// Worker heartbeat interval in milliseconds; leases expire after three missed
    /// [env: RAYFARM_HEARTBEAT_MS] [default: 2000].
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub heartbeat_ms: Option<u64>,
    /// Scheduling policy: notail (keeps every node busy to the last bucket: cost order,
    /// speed-aware assignment, splitting, endgame copies) or fcfs (first come, first
    /// served) [env: RAYFARM_POLICY] [default: notail].
    #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(crate::scheduler::POLICIES))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub policy: Option<String>,
    /// Serve plain TCP, not TLS: anyone on the network can read the scenes and images,
    /// and the peers must be given --insecure-plaintext too [env:
    /// RAYFARM_INSECURE_PLAINTEXT] [default: false: TLS, with a self-signed certificate
    /// made in the data dir whose pin the key files there carry].
    #[arg(long, num_args = 0..=1, default_missing_value = "true")]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub insecure_plaintext: Option<bool>,
    /// TLS is on by default; kept so that settings from before still read (`tls =
    /// false` is refused: say insecure_plaintext) [env: RAYFARM_TLS].
    #[arg(long, num_args = 0..=1, default_missing_value = "true", hide = true)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tls: Option<bool>,
    /// Largest image side a submission may ask for, in pixels [env: RAYFARM_MAX_SIDE]
    /// [default: 16384].
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_side: Option<u32>,
    /// Largest image a submission may ask for, in pixels [env: RAYFARM_MAX_PIXELS]
    /// [default: 67108864].
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_pixels: Option<u64>,
    /// Most samples per pixel a submission may ask for [env: RAYFARM_MAX_SPP]
    /// [default: 1048576].
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_spp: Option<u32>,
    /// Largest scene (description and assets as they travel), in MiB; at most the frame
    /// limit [env: RAYFARM_MAX_SCENE_MIB] [default: the frame limit].
    #[arg(long, value_name = "MIB")]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_scene_mib: Option<u64>,
    /// Most bytes the images of one submission may decode to, in MiB (as a worker holds
    /// them: a byte a channel, four for 16-bit and float files)
    /// [env: RAYFARM_MAX_IMAGE_MIB] [default: 2048].
    #[arg(long, value_name = "MIB")]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_image_mib: Option<u64>,
    /// Fail a job once it has failed on this many distinct workers (its scene does not
    /// build, a render panics); each is kept off the job after its failure
    /// [env: RAYFARM_FAIL_AFTER_WORKERS] [default: 2].
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fail_after_workers: Option<u32>,
    /// Most connections at once [env: RAYFARM_MAX_CONNECTIONS] [default: 256].
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_connections: Option<usize>,
    /// Most connections at once from one address [env: RAYFARM_MAX_CONNECTIONS_PER_ADDR]
    /// [default: 64].
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_connections_per_addr: Option<usize>,
    /// Memory for the films of finished jobs, in MiB, newest kept first (older ones are
    /// let go; their images stay on disk) [env: RAYFARM_FINISHED_FILMS_MIB] [default: 1024].
    #[arg(long, value_name = "MIB")]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub finished_films_mib: Option<u64>,
    /// Memory live jobs may hold, MiB: their assets, and the worst case of the films of
    /// those started (144 bytes a pixel); a larger job is refused at submit, and jobs
    /// wait to start until they fit [env: RAYFARM_JOB_MEMORY_MIB] [default: half the
    /// machine's memory].
    #[arg(long, value_name = "MIB")]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub job_memory_mib: Option<u64>,
    /// Log filter, as RUST_LOG [env: RAYFARM_LOG] [default: RUST_LOG, else info].
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub log: Option<String>,
}

/// The keys of [`Settings`]; only the log filter changes without a restart.
pub const KEYS: &[Key] = &[
    key("listen", Kind::Str, false),
    key("data_dir", Kind::Str, false),
    key("heartbeat_ms", Kind::Int, false),
    key("policy", Kind::Str, false),
    key("insecure_plaintext", Kind::Bool, false),
    key("tls", Kind::Bool, false),
    key("max_side", Kind::Int, false),
    key("max_pixels", Kind::Int, false),
    key("max_spp", Kind::Int, false),
    key("max_scene_mib", Kind::Int, false),
    key("max_image_mib", Kind::Int, false),
    key("fail_after_workers", Kind::Int, false),
    key("max_connections", Kind::Int, false),
    key("max_connections_per_addr", Kind::Int, false),
    key("finished_films_mib", Kind::Int, false),
    key("job_memory_mib", Kind::Int, false),
    key("log", Kind::Str, true),
];

const fn key(name: &'static str, kind: Kind, live: bool) -> Key {
    Key { name, kind, live }
}

/// The merged settings, resolved.
#[derive(Debug)]
pub struct Resolved {
    /// The daemon's configuration.
    pub config: Config,
    /// Where to listen.
    pub listen: String,
    /// The log filter, when a layer sets one.
    pub log: Option<String>,
}

/// Resolves `layers`, refusing bad values by where they came from.
pub fn resolve(layers: &Layers) -> Result<Resolved, ConfigError> {
    let s: Settings = layers.settings()?;
    let mut config = Config::new(s.data_dir.unwrap_or_else(|| "rayfarm-data".into()));
    if let Some(ms) = s.heartbeat_ms {
        if !(50..=3_600_000).contains(&ms) {
            return Err(layers.refuse("heartbeat_ms", format!("{ms}: from 50 to 3600000")));
        }
        config.heartbeat = Duration::from_millis(ms);
    }
    if let Some(p) = s.policy {
        if !crate::scheduler::POLICIES.contains(&p.as_str()) {
            return Err(layers.refuse(
                "policy",
                format!("{p:?}: one of {}", crate::scheduler::POLICIES.join(", ")),
            ));
        }
        config.policy = p;
    }
    config.insecure_plaintext = s.insecure_plaintext.unwrap_or(false);
    match s.tls {
        Some(false) => {
            return Err(layers.refuse(
                "tls",
                "TLS is on unless insecure_plaintext = true (the peers need \
                 --insecure-plaintext too)",
            ));
        }
        Some(true) if config.insecure_plaintext => {
            return Err(layers.refuse("tls", "given with insecure_plaintext: choose one"));
        }
        _ => {}
    }
    let positive = |k: &str, v: u64| match v {
        0 => Err(layers.refuse(k, "at least 1")),
        v => Ok(v),
    };
    if let Some(v) = s.max_side {
        config.limits.max_side = positive("max_side", v.into())? as u32;
    }
    if let Some(v) = s.max_pixels {
        config.limits.max_pixels = positive("max_pixels", v)?;
    }
    if let Some(v) = s.max_spp {
        config.limits.max_spp = positive("max_spp", v.into())? as u32;
    }
    if let Some(mib) = s.max_scene_mib {
        let frame = rayfarm_protocol::DEFAULT_MAX_FRAME as u64;
        let bytes = positive("max_scene_mib", mib)?.saturating_mul(1 << 20);
        if bytes > frame {
            return Err(layers.refuse(
                "max_scene_mib",
                format!("{mib}: at most the frame limit, {} MiB", frame >> 20),
            ));
        }
        config.limits.max_scene_bytes = bytes;
    }
    if let Some(mib) = s.max_image_mib {
        config.limits.max_image_bytes = positive("max_image_mib", mib)?.saturating_mul(1 << 20);
    }
    if let Some(v) = s.fail_after_workers {
        config.fail_after_workers = positive("fail_after_workers", v.into())? as u32;
    }
    if let Some(v) = s.max_connections {
        config.max_connections = positive("max_connections", v as u64)? as usize;
    }
    if let Some(v) = s.max_connections_per_addr {
        config.max_connections_per_addr = positive("max_connections_per_addr", v as u64)? as usize;
    }
    if let Some(mib) = s.finished_films_mib {
        // 0 keeps none.
        config.finished_films_bytes = mib.saturating_mul(1 << 20);
    }
    if let Some(mib) = s.job_memory_mib {
        config.job_memory_bytes = positive("job_memory_mib", mib)?.saturating_mul(1 << 20);
    }
    if let Some(l) = &s.log {
        tracing_subscriber::EnvFilter::try_new(l).map_err(|e| layers.refuse("log", e))?;
    }
    Ok(Resolved {
        config,
        listen: s.listen.unwrap_or_else(|| "0.0.0.0:7878".into()),
        log: s.log,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn layers(flags: Settings, file: &str, env: &[(&str, &str)]) -> Result<Layers, ConfigError> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("master.toml");
        std::fs::write(&path, file).unwrap();
        let env: Vec<(String, String)> = env
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        Layers::read::<Settings>(KEYS, &flags, Some(&path), Path::new("/x"), |k| {
            env.iter().find(|(n, _)| n == k).map(|(_, v)| v.clone())
        })
    }

    #[test]
    fn limits_come_from_the_layers_and_bad_ones_are_refused_by_origin() {
        let r = resolve(
            &layers(
                Settings::default(),
                "max_spp = 4096\nmax_side = 2048\n",
                &[("RAYFARM_MAX_CONNECTIONS_PER_ADDR", "8")],
            )
            .unwrap(),
        )
        .unwrap();
        assert_eq!(r.config.limits.max_spp, 4096);
        assert_eq!(r.config.limits.max_side, 2048);
        assert_eq!(r.config.max_connections_per_addr, 8);
        assert_eq!(r.config.max_connections, 256, "default kept");
        let err = resolve(&layers(Settings::default(), "max_spp = 0\n", &[]).unwrap()).unwrap_err();
        assert!(
            err.to_string().contains("master.toml:1: key `max_spp`"),
            "{err}"
        );
        let err = resolve(
            &layers(
                Settings::default(),
                "",
                &[("RAYFARM_MAX_SCENE_MIB", "100000")],
            )
            .unwrap(),
        )
        .unwrap_err();
        assert!(err.to_string().contains("RAYFARM_MAX_SCENE_MIB"), "{err}");
    }

    #[test]
    fn tls_is_on_unless_insecure_plaintext_and_an_old_tls_key_still_reads() {
        let tls = |file: &str, env: &[(&str, &str)]| {
            resolve(&layers(Settings::default(), file, env).unwrap())
                .map(|r| r.config.insecure_plaintext)
                .map_err(|e| e.to_string())
        };
        assert_eq!(tls("", &[]), Ok(false), "TLS by default");
        assert_eq!(tls("tls = true\n", &[]), Ok(false));
        assert_eq!(tls("insecure_plaintext = true\n", &[]), Ok(true));
        assert_eq!(tls("", &[("RAYFARM_INSECURE_PLAINTEXT", "true")]), Ok(true));
        let e = tls("tls = false\n", &[]).unwrap_err();
        assert!(
            e.contains("master.toml:1: key `tls`") && e.contains("insecure_plaintext = true"),
            "{e}"
        );
        let e = tls("tls = true\ninsecure_plaintext = true\n", &[]).unwrap_err();
        assert!(e.contains("choose one"), "{e}");
    }

    #[test]
    fn the_image_budget_and_the_poison_threshold_are_settings() {
        let r = resolve(&layers(Settings::default(), "", &[]).unwrap()).unwrap();
        assert_eq!(r.config.limits.max_image_bytes, 2 << 30);
        assert_eq!(r.config.fail_after_workers, 2);
        let r = resolve(
            &layers(
                Settings::default(),
                "max_image_mib = 8192\n",
                &[("RAYFARM_FAIL_AFTER_WORKERS", "3")],
            )
            .unwrap(),
        )
        .unwrap();
        assert_eq!(r.config.limits.max_image_bytes, 8 << 30);
        assert_eq!(r.config.fail_after_workers, 3);
        let err = resolve(&layers(Settings::default(), "fail_after_workers = 0\n", &[]).unwrap())
            .unwrap_err();
        assert!(err.to_string().contains("fail_after_workers"), "{err}");
    }

    #[test]
    fn the_finished_films_budget_is_a_setting_in_mib() {
        let r = resolve(&layers(Settings::default(), "", &[]).unwrap()).unwrap();
        assert_eq!(
            r.config.finished_films_bytes,
            crate::state::FINISHED_FILMS_BYTES
        );
        let r = resolve(&layers(Settings::default(), "finished_films_mib = 4096\n", &[]).unwrap())
            .unwrap();
        assert_eq!(r.config.finished_films_bytes, 4 << 30);
        let r = resolve(
            &layers(
                Settings::default(),
                "",
                &[("RAYFARM_FINISHED_FILMS_MIB", "0")],
            )
            .unwrap(),
        )
        .unwrap();
        assert_eq!(r.config.finished_films_bytes, 0, "0 keeps none");
    }

    #[test]
    fn flags_beat_the_environment_which_beats_the_file_which_beats_the_defaults() {
        let flags = Settings {
            policy: Some("fcfs".into()),
            ..Settings::default()
        };
        let r = resolve(
            &layers(
                flags,
                "policy = \"notail\"\nheartbeat_ms = 500\nlisten = \"0.0.0.0:1\"\n",
                &[
                    ("RAYFARM_LISTEN", "127.0.0.1:9"),
                    ("RAYFARM_HEARTBEAT_MS", ""),
                ],
            )
            .unwrap(),
        )
        .unwrap();
        assert_eq!(r.config.policy, "fcfs");
        assert_eq!(r.listen, "127.0.0.1:9");
        assert_eq!(
            r.config.heartbeat,
            Duration::from_millis(500),
            "an empty variable is unset"
        );
        assert_eq!(r.config.data_dir, PathBuf::from("rayfarm-data"));
        let d = resolve(&layers(Settings::default(), "", &[]).unwrap()).unwrap();
        assert_eq!(d.listen, "0.0.0.0:7878");
        assert_eq!(d.config.heartbeat, Duration::from_secs(2));
    }

    #[test]
    fn bad_values_are_refused_naming_the_file_line_key_or_variable() {
        let err = resolve(&layers(Settings::default(), "\n\npolicy = \"fastest\"\n", &[]).unwrap())
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("master.toml:3: key `policy`") && err.contains("fastest"),
            "{err}"
        );
        let err = layers(Settings::default(), "heartbeat_ms = \"soon\"\n", &[])
            .unwrap_err()
            .to_string();
        assert!(err.contains("master.toml:1: key `heartbeat_ms`"), "{err}");
        let err =
            resolve(&layers(Settings::default(), "", &[("RAYFARM_HEARTBEAT_MS", "1")]).unwrap())
                .unwrap_err()
                .to_string();
        assert!(err.starts_with("RAYFARM_HEARTBEAT_MS"), "{err}");
    }
}
