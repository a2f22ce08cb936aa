//! Layered settings for the daemons: a TOML file, `RAYFARM_*` environment variables and
//! command-line flags, in that order of strength (flag > environment > file > default).
//!
//! Owns reading and merging the layers, errors that name where a bad value came from
//! (the file and line, the variable, the flag), and telling which keys a reload
//! changed. It knows each daemon's keys only through the [`Key`] table the daemon
//! passes; it must not know what a key means (the daemons resolve the merged
//! settings into their own configuration). The master uses it too.

use std::path::{Path, PathBuf};

use serde::Serialize;
use serde::de::DeserializeOwned;
use toml::{Table, Value};

/// What a key's value is, for reading it from an environment variable (a file says
/// so itself).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// Text (addresses, paths, names, schedules).
    Str,
    /// A whole number.
    Int,
    /// A number.
    Float,
    /// `true` or `false`.
    Bool,
}

/// One setting a daemon reads.
#[derive(Clone, Copy, Debug)]
pub struct Key {
    /// The key in the file; the flag is `--` + it with `-` for `_`, the variable
    /// `RAYFARM_` + it upper-cased.
    pub name: &'static str,
    /// Its type, for the environment.
    pub kind: Kind,
    /// Whether a running daemon applies a new value on SIGHUP (else: at restart).
    pub live: bool,
}

impl Key {
    /// `RAYFARM_NAME`.
    pub fn env_var(&self) -> String {
        format!("RAYFARM_{}", self.name.to_ascii_uppercase())
    }

    /// `--name`.
    pub fn flag(&self) -> String {
        format!("--{}", self.name.replace('_', "-"))
    }
}

/// Why settings could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not valid TOML, or a key in it is unknown or of the wrong type.
    #[error("{}:{line}: {}{message}", path.display(), key.as_ref().map(|k| format!("key `{k}`: ")).unwrap_or_default())]
    File {
        /// The file.
        path: PathBuf,
        /// 1-based line of the problem.
        line: usize,
        /// The key on that line, when there is one.
        key: Option<String>,
        /// What is wrong.
        message: String,
    },
    /// An environment variable does not hold a value of its key's type.
    #[error("{var}={value:?}: {message}")]
    Env {
        /// The variable.
        var: String,
        /// Its value.
        value: String,
        /// What is wrong.
        message: String,
    },
    /// A value of the right type that the daemon refuses (out of range, unparsable
    /// schedule), with where it came from.
    #[error("{origin}: {message}")]
    Value {
        /// `--flag`, `RAYFARM_VAR`, or `FILE:LINE: key `k``.
        origin: String,
        /// What is wrong.
        message: String,
    },
}

/// The layers of one daemon's settings: the fixed ones (flags, environment) and the
/// file, which a reload reads again.
#[derive(Clone, Debug)]
pub struct Layers {
    keys: &'static [Key],
    /// The file: `--config`, or the default path when it exists; `None`: no file.
    path: Option<PathBuf>,
    /// Its text as last read, for naming lines.
    file_text: String,
    file: Table,
    env: Table,
    flags: Table,
}

impl Layers {
    /// Reads every layer. `flags` is the daemon's flag struct as settings (unset flags
    /// left out); `path` the file named by `--config` (an error if missing) or else
    /// `default_path` when it exists; `env` looks up a variable (`std::env::var` in the
    /// daemons, a map in tests). `T` checks the file's keys and types.
    pub fn read<T: DeserializeOwned>(
        keys: &'static [Key],
        flags: &impl Serialize,
        path: Option<&Path>,
        default_path: &Path,
        env: impl Fn(&str) -> Option<String>,
    ) -> Result<Self, ConfigError> {
        let path = match path {
            Some(p) => Some(p.to_path_buf()),
            None => default_path.exists().then(|| default_path.to_path_buf()),
        };
        let flags = Table::try_from(flags).map_err(|e| ConfigError::Value {
            origin: "command line".into(),
            message: e.to_string(),
        })?;
        let mut layers = Self {
            keys,
            path,
            file_text: String::new(),
            file: Table::new(),
            env: env_table(keys, env)?,
            flags,
        };
        layers.reread_file::<T>()?;
        Ok(layers)
    }

    /// Reads the file again (for SIGHUP). On error the old file layer stays.
    pub fn reread_file<T: DeserializeOwned>(&mut self) -> Result<(), ConfigError> {
        let Some(path) = &self.path else {
            return Ok(());
        };
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.clone(),
            source,
        })?;
        self.file = parse_file::<T>(path, &text)?;
        self.file_text = text;
        Ok(())
    }

    /// The file in use, if any.
    pub fn path(&self) -> Option<&Path> {
        self.path.as_deref()
    }

    /// Every layer merged, the stronger over the weaker.
    pub fn merged(&self) -> Table {
        let mut t = self.file.clone();
        for layer in [&self.env, &self.flags] {
            for (k, v) in layer {
                t.insert(k.clone(), v.clone());
            }
        }
        t
    }

    /// The merged settings as `T`.
    pub fn settings<T: DeserializeOwned>(&self) -> Result<T, ConfigError> {
        T::deserialize(self.merged()).map_err(|e| ConfigError::Value {
            origin: "settings".into(),
            message: e.to_string(),
        })
    }

    /// Where the value of `key` in force came from: `--flag`, `RAYFARM_VAR=…`, or
    /// `FILE:LINE: key `k``; "default" when no layer sets it.
    pub fn origin(&self, key: &str) -> String {
        let k = self.keys.iter().find(|k| k.name == key);
        if self.flags.contains_key(key) {
            return k.map_or_else(|| key.to_string(), Key::flag);
        }
        if self.env.contains_key(key) {
            return k.map_or_else(|| key.to_string(), Key::env_var);
        }
        if let (true, Some(path)) = (self.file.contains_key(key), &self.path) {
            let line = line_of_key(&self.file_text, key).unwrap_or(1);
            return format!("{}:{line}: key `{key}`", path.display());
        }
        format!("default {key}")
    }

    /// An error for a refused value of `key`, naming where it came from.
    pub fn refuse(&self, key: &str, message: impl std::fmt::Display) -> ConfigError {
        ConfigError::Value {
            origin: self.origin(key),
            message: message.to_string(),
        }
    }

    /// The keys whose merged values differ between `old` and `new`, split into those
    /// a running daemon applies and those that wait for a restart.
    pub fn changes(&self, old: &Table, new: &Table) -> (Vec<&'static str>, Vec<&'static str>) {
        let (mut live, mut restart) = (Vec::new(), Vec::new());
        for k in self.keys {
            if old.get(k.name) != new.get(k.name) {
                if k.live {
                    live.push(k.name);
                } else {
                    restart.push(k.name);
                }
            }
        }
        (live, restart)
    }
}

/// The environment layer: `RAYFARM_KEY` for each key that has one set (and non-empty).
fn env_table(keys: &[Key], env: impl Fn(&str) -> Option<String>) -> Result<Table, ConfigError> {
    let mut t = Table::new();
    for k in keys {
        let var = k.env_var();
        let Some(raw) = env(&var).filter(|v| !v.trim().is_empty()) else {
            continue;
        };
        let s = raw.trim();
        let bad = |what: &str| ConfigError::Env {
            var: var.clone(),
            value: raw.clone(),
            message: format!("expected {what}"),
        };
        let v = match k.kind {
            Kind::Str => Value::String(raw.clone()),
            Kind::Int => Value::Integer(s.parse().map_err(|_| bad("a whole number"))?),
            Kind::Float => Value::Float(s.parse().map_err(|_| bad("a number"))?),
            Kind::Bool => Value::Boolean(match s {
                "1" | "true" | "yes" | "on" => true,
                "0" | "false" | "no" | "off" => false,
                _ => return Err(bad("true or false")),
            }),
        };
        t.insert(k.name.to_string(), v);
    }
    Ok(t)
}

/// Parses a settings file, checking its keys and types against `T`.
fn parse_file<T: DeserializeOwned>(path: &Path, text: &str) -> Result<Table, ConfigError> {
    let err = |e: toml::de::Error| {
        let at = e.span().map_or(0, |s| s.start);
        let line = text[..at.min(text.len())].matches('\n').count() + 1;
        let key = text
            .lines()
            .nth(line - 1)
            .and_then(|l| l.split_once('='))
            .map(|(k, _)| k.trim().trim_matches('"').to_string())
            .filter(|k| !k.is_empty() && !k.starts_with('#'));
        ConfigError::File {
            path: path.to_path_buf(),
            line,
            key,
            message: e.message().trim().to_string(),
        }
    };
    let table: Table = toml::from_str(text).map_err(err)?;
    // Types and unknown keys, with the span of the offender.
    toml::from_str::<T>(text).map_err(err)?;
    Ok(table)
}

/// The 1-based line where `key = …` is set in `text`.
fn line_of_key(text: &str, key: &str) -> Option<usize> {
    text.lines()
        .position(|l| {
            l.split_once('=')
                .is_some_and(|(k, _)| k.trim().trim_matches('"') == key)
        })
        .map(|i| i + 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;
    use std::collections::HashMap;

    #[derive(Debug, Default, Serialize, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct S {
        #[serde(skip_serializing_if = "Option::is_none")]
        master: Option<String>,
        #[serde(skip_serializing_if = "Option::is_none")]
        threads: Option<i64>,
        #[serde(skip_serializing_if = "Option::is_none")]
        busy: Option<f64>,
        #[serde(skip_serializing_if = "Option::is_none")]
        quiet: Option<bool>,
    }

    const KEYS: &[Key] = &[
        Key {
            name: "master",
            kind: Kind::Str,
            live: false,
        },
        Key {
            name: "threads",
            kind: Kind::Int,
            live: false,
        },
        Key {
            name: "busy",
            kind: Kind::Float,
            live: true,
        },
        Key {
            name: "quiet",
            kind: Kind::Bool,
            live: true,
        },
    ];

    fn file(text: &str) -> (tempfile::TempDir, PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("worker.toml");
        std::fs::write(&path, text).unwrap();
        (dir, path)
    }

    fn env(pairs: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let m: HashMap<String, String> = pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |k| m.get(k).cloned()
    }

    fn read(flags: &S, path: &Path, e: &[(&str, &str)]) -> Result<Layers, ConfigError> {
        Layers::read::<S>(KEYS, flags, Some(path), Path::new("/nonexistent"), env(e))
    }

    #[test]
    fn a_flag_beats_the_environment_which_beats_the_file_which_beats_the_default() {
        let (_d, path) = file("master = \"file:1\"\nthreads = 3\nbusy = 10.0\n");
        let flags = S {
            master: Some("flag:1".into()),
            ..S::default()
        };
        let l = read(
            &flags,
            &path,
            &[("RAYFARM_MASTER", "env:1"), ("RAYFARM_THREADS", "7")],
        )
        .unwrap();
        let s: S = l.settings().unwrap();
        assert_eq!(
            s,
            S {
                master: Some("flag:1".into()),
                threads: Some(7),
                busy: Some(10.0),
                quiet: None,
            }
        );
        assert_eq!(l.origin("master"), "--master");
        assert_eq!(l.origin("threads"), "RAYFARM_THREADS");
        assert_eq!(
            l.origin("busy"),
            format!("{}:3: key `busy`", path.display())
        );
        assert_eq!(l.origin("quiet"), "default quiet");
    }

    #[test]
    fn environment_values_are_read_by_their_keys_type_and_refused_by_name_when_wrong() {
        let (_d, path) = file("");
        let l = read(
            &S::default(),
            &path,
            &[("RAYFARM_BUSY", "2.5"), ("RAYFARM_QUIET", "yes")],
        )
        .unwrap();
        let s: S = l.settings().unwrap();
        assert_eq!((s.busy, s.quiet), (Some(2.5), Some(true)));
        let err = read(&S::default(), &path, &[("RAYFARM_THREADS", "many")])
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("RAYFARM_THREADS") && err.contains("many"),
            "{err}"
        );
    }

    #[test]
    fn a_bad_file_is_refused_naming_the_file_the_line_and_the_key() {
        let (_d, path) = file("master = \"a:1\"\n\nthreads = \"four\"\n");
        let err = read(&S::default(), &path, &[]).unwrap_err().to_string();
        let want = format!("{}:3: key `threads`", path.display());
        assert!(err.starts_with(&want), "{err}");
        let (_d, path) = file("# comment\nthraeds = 4\n");
        let err = read(&S::default(), &path, &[]).unwrap_err().to_string();
        assert!(
            err.contains(":2:") && err.contains("thraeds") && err.contains("unknown"),
            "{err}"
        );
        let (_d, path) = file("master = \n");
        let err = read(&S::default(), &path, &[]).unwrap_err().to_string();
        assert!(err.contains(":1:"), "{err}");
    }

    #[test]
    fn a_named_file_must_exist_but_a_missing_default_is_no_file() {
        let err = read(&S::default(), Path::new("/nonexistent/w.toml"), &[])
            .unwrap_err()
            .to_string();
        assert!(err.contains("/nonexistent/w.toml"), "{err}");
        let l = Layers::read::<S>(
            KEYS,
            &S::default(),
            None,
            Path::new("/nonexistent/w.toml"),
            env(&[]),
        )
        .unwrap();
        assert!(l.path().is_none());
    }

    #[test]
    fn a_reload_reports_live_and_restart_changes_and_keeps_flags_on_top() {
        let (_d, path) = file("master = \"a:1\"\nbusy = 10.0\n");
        let flags = S {
            threads: Some(2),
            ..S::default()
        };
        let mut l = read(&flags, &path, &[]).unwrap();
        let before = l.merged();
        std::fs::write(&path, "master = \"b:1\"\nbusy = 20.0\nthreads = 8\n").unwrap();
        l.reread_file::<S>().unwrap();
        let after = l.merged();
        assert_eq!(l.changes(&before, &after), (vec!["busy"], vec!["master"]));
        assert_eq!(after.get("threads"), Some(&Value::Integer(2)));
        // A broken file on reload is an error and the old layer stays.
        std::fs::write(&path, "busy = [\n").unwrap();
        assert!(l.reread_file::<S>().is_err());
        assert_eq!(l.merged(), after);
    }
}
