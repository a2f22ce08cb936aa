//! The master's two keys, one per role, kept in its data dir.
//!
//! On first start the master writes `worker.key` and `client.key` (32 random bytes as
//! 64 hex digits, mode 0600, and with TLS on the certificate's pin: the format is
//! [`rayfarm_protocol::key_file`]'s); later starts read them, make them 0600 if they were
//! not, and write the pin into one that lacks it (a file from before pins). Workers are
//! given the one, users of the CLI the other; the roles are separate, so a worker key
//! cannot submit, cancel or read jobs. This module owns those files and nothing else:
//! the proofs are [`rayfarm_protocol::auth`]'s.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use rayfarm_protocol::tls::Pin;
use rayfarm_protocol::{Key, KeyError, KeyFile, Role, private};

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
    /// Reads the keys in `data_dir`, writing each that is missing; with TLS on, `pin` is
    /// the certificate's, written into each key file that does not hold it yet.
    pub fn load_or_create(data_dir: &Path, pin: Option<Pin>) -> Result<Self, KeyError> {
        Ok(Self {
            worker: load_or_create(&key_path(data_dir, Role::Worker), pin)?,
            client: load_or_create(&key_path(data_dir, Role::Client), pin)?,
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

fn load_or_create(path: &Path, pin: Option<Pin>) -> Result<Key, KeyError> {
    let io = |source| KeyError::Read {
        path: path.to_path_buf(),
        source,
    };
    let fresh = KeyFile {
        key: Key::generate()?,
        pin,
    };
    // Written whole beside it and linked into place, which fails if it exists: a crash
    // never leaves a key file half written, and a master starting beside us keeps its own.
    let tmp = path.with_extension("key.new");
    let write_tmp = || -> std::io::Result<()> {
        let mut f = private::create(&tmp)?;
        f.write_all(fresh.to_text().as_bytes())?;
        f.sync_all()
    };
    write_tmp().map_err(io)?;
    let linked = std::fs::hard_link(&tmp, path);
    let _ = std::fs::remove_file(&tmp);
    match linked {
        Ok(()) => {
            let dir = path.parent().filter(|d| !d.as_os_str().is_empty());
            crate::journal::sync_dir(dir.unwrap_or(Path::new("."))).map_err(io)?;
            tracing::info!(path = %path.display(), "wrote a new key");
            Ok(fresh.key)
        }
        // Written before (or by a master starting beside us): read it.
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
            if let Some(mode) = private::restrict(path).map_err(io)? {
                tracing::warn!(
                    path = %path.display(),
                    "key file had mode {mode:04o}, which let others on this machine read it: \
                     made it 0600"
                );
            }
            let mut file = KeyFile::read(path)?;
            if let Some(pin) = pin
                && file.pin != Some(pin)
            {
                let had = file.pin.replace(pin);
                rewrite(path, &file).map_err(io)?;
                let path = path.display();
                if had.is_none() {
                    tracing::info!(%path, "wrote the TLS pin into the key file");
                } else {
                    tracing::warn!(
                        %path,
                        "the TLS certificate changed: wrote its pin into the key file; give \
                         the peers this file again"
                    );
                }
            }
            Ok(file.key)
        }
        Err(source) => Err(io(source)),
    }
}

/// Replaces a key file whole: a temporary beside it, synced, renamed over it.
fn rewrite(path: &Path, file: &KeyFile) -> std::io::Result<()> {
    let tmp = path.with_extension("key.tmp");
    let mut f = private::create(&tmp)?;
    f.write_all(file.to_text().as_bytes())?;
    f.sync_all()?;
    std::fs::rename(&tmp, path)?;
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty());
    crate::journal::sync_dir(dir.unwrap_or(Path::new(".")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_start_writes_two_private_keys_and_later_starts_read_them() {
        let dir = tempfile::tempdir().unwrap();
        let first = Keys::load_or_create(dir.path(), None).unwrap();
        assert_ne!(first.worker, first.client, "the roles have separate keys");
        for role in [Role::Worker, Role::Client] {
            let path = key_path(dir.path(), role);
            let file = KeyFile::load(&path).unwrap();
            assert_eq!((&file.key, file.pin), (first.for_role(role), None));
            #[cfg(unix)]
            {
                use std::os::unix::fs::PermissionsExt as _;
                let mode = std::fs::metadata(&path).unwrap().permissions().mode();
                assert_eq!(mode & 0o777, 0o600, "{}", path.display());
            }
        }
        let again = Keys::load_or_create(dir.path(), None).unwrap();
        assert_eq!((again.worker, again.client), (first.worker, first.client));
    }

    #[test]
    fn the_pin_is_written_into_new_key_files_and_added_to_old_ones() {
        let dir = tempfile::tempdir().unwrap();
        let pin = Pin::of(b"a certificate");
        let keys = Keys::load_or_create(dir.path(), Some(pin)).unwrap();
        let worker = key_path(dir.path(), Role::Worker);
        assert_eq!(KeyFile::load(&worker).unwrap().pin, Some(pin));
        // A key file from before pins: the key is kept, the pin added.
        let client = key_path(dir.path(), Role::Client);
        std::fs::write(&client, format!("{}\n", keys.client.to_hex())).unwrap();
        let other = Pin::of(b"a new certificate");
        let again = Keys::load_or_create(dir.path(), Some(other)).unwrap();
        assert_eq!(again.client, keys.client);
        for path in [&worker, &client] {
            let file = KeyFile::load(path).unwrap();
            assert_eq!(file.pin, Some(other), "{}", path.display());
        }
        // With TLS off the pins are left alone.
        Keys::load_or_create(dir.path(), None).unwrap();
        assert_eq!(KeyFile::load(&worker).unwrap().pin, Some(other));
    }

    #[cfg(unix)]
    #[test]
    fn a_key_file_others_may_read_is_made_private() {
        use std::os::unix::fs::PermissionsExt as _;
        let dir = tempfile::tempdir().unwrap();
        Keys::load_or_create(dir.path(), None).unwrap();
        let path = key_path(dir.path(), Role::Worker);
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
        Keys::load_or_create(dir.path(), None).unwrap();
        let mode = std::fs::metadata(&path).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o600);
    }

    #[test]
    fn a_damaged_key_file_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join(WORKER_KEY_FILE), "not a key").unwrap();
        let e = Keys::load_or_create(dir.path(), None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("worker.key") && e.contains("hex digits"), "{e}");
    }
}
