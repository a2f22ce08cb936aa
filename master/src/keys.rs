//! The master's two keys, one per role, kept in its data dir.
//!
//! On first start the master writes `worker.key` and `client.key` (32 random bytes as
//! 64 hex digits, mode 0600); later starts read them. Workers are given the one, users
//! of the CLI the other; the roles are separate, so a worker key cannot submit, cancel
//! or read jobs. This module owns those files and nothing else: the proofs are
//! [`rayfarm_protocol::auth`]'s.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use rayfarm_protocol::{Key, KeyError, Role};

/// File name of the worker key in the data dir.
pub const WORKER_KEY_FILE: &str = "worker.key";
/// File name of the client key in the data dir.
pub const CLIENT_KEY_FILE: &str = "client.key";

/// Where `role`'s key lives in `data_dir`.
pub fn key_path(data_dir: &Path, role: Role) -> PathBuf {
    data_dir.join(match role {
        Role::Worker => WORKER_KEY_FILE,
        Role::Client => CLIENT_KEY_FILE,
    })
}

/// Both roles' keys.
#[derive(Clone, Debug)]
pub struct Keys {
    /// What workers present.
    pub worker: Key,
    /// What clients (the CLI) present.
    pub client: Key,
}

impl Keys {
    /// Reads the keys in `data_dir`, writing each that is missing.
    pub fn load_or_create(data_dir: &Path) -> Result<Self, KeyError> {
        Ok(Self {
            worker: load_or_create(&key_path(data_dir, Role::Worker))?,
            client: load_or_create(&key_path(data_dir, Role::Client))?,
        })
    }

    /// The key `role` must prove.
    pub fn for_role(&self, role: Role) -> &Key {
        match role {
            Role::Worker => &self.worker,
            Role::Client => &self.client,
        }
    }
}

fn load_or_create(path: &Path) -> Result<Key, KeyError> {
    let key = Key::generate()?;
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create_new(true);
    #[cfg(unix)]
    std::os::unix::fs::OpenOptionsExt::mode(&mut options, 0o600);
    match options.open(path) {
        Ok(mut f) => {
            f.write_all(format!("{}\n", key.to_hex()).as_bytes())
                .and_then(|()| f.sync_all())
                .map_err(|source| KeyError::Read {
                    path: path.to_path_buf(),
                    source,
                })?;
            tracing::info!(path = %path.display(), "wrote a new key");
            Ok(key)
        }
        // Written before (or by a master starting beside us): read it.
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
            warn_if_shared(path);
            Key::load(path)
        }
        Err(source) => Err(KeyError::Read {
            path: path.to_path_buf(),
            source,
        }),
    }
}

/// A key file others may read is a key others may have: say so.
fn warn_if_shared(path: &Path) {
    #[cfg(unix)]
    if let Ok(meta) = std::fs::metadata(path) {
        use std::os::unix::fs::PermissionsExt as _;
        let mode = meta.permissions().mode() & 0o777;
        if mode & 0o077 != 0 {
            tracing::warn!(
                path = %path.display(),
                "key file has mode {mode:o}: others on this machine can read it (chmod 600)"
            );
        }
    }
    #[cfg(not(unix))]
    let _ = path;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_start_writes_two_private_keys_and_later_starts_read_them() {
        let dir = tempfile::tempdir().unwrap();
        let first = Keys::load_or_create(dir.path()).unwrap();
        assert_ne!(first.worker, first.client, "the roles have separate keys");
        for role in [Role::Worker, Role::Client] {
            let path = key_path(dir.path(), role);
            assert_eq!(&Key::load(&path).unwrap(), first.for_role(role));
            #[cfg(unix)]
            {
                use std::os::unix::fs::PermissionsExt as _;
                let mode = std::fs::metadata(&path).unwrap().permissions().mode();
                assert_eq!(mode & 0o777, 0o600, "{}", path.display());
            }
        }
        let again = Keys::load_or_create(dir.path()).unwrap();
        assert_eq!((again.worker, again.client), (first.worker, first.client));
    }

    #[test]
    fn a_damaged_key_file_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join(WORKER_KEY_FILE), "not a key").unwrap();
        let e = Keys::load_or_create(dir.path()).unwrap_err().to_string();
        assert!(e.contains("worker.key") && e.contains("hex digits"), "{e}");
    }
}
