//! A key file: what a worker or a client is given to reach the master.
//!
//! The master writes one per role in its data dir. Its first line is the role's key (64
//! hex digits); with TLS on, a second line `tls-pin HEX` holds the fingerprint of the
//! master's certificate, so that the one file is all a peer needs to speak TLS to it. A
//! file of the key alone (written before the pin was) still loads, without a pin.
//!
//! A peer refuses a key file of its own user that group or others may read, as ssh
//! refuses such a private key, naming the file and the `chmod` that fixes it. This module
//! owns the file's format and that check; the key's use is [`crate::auth`]'s, the pin's
//! [`crate::tls`]'s.

use std::path::Path;

use crate::auth::{Key, KeyError};
use crate::private;
use crate::tls::Pin;

/// What the pin line of a key file starts with.
const PIN_PREFIX: &str = "tls-pin ";

/// A role's key, and the master's certificate pin when the file holds one.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct KeyFile {
    /// The role's shared secret.
    pub key: Key,
    /// The fingerprint of the master's TLS certificate; `None` in a file written before
    /// masters pinned their certificate in it, or by a master with TLS off.
    pub pin: Option<Pin>,
}

impl KeyFile {
    /// Reads a key file a peer was given, refusing one of ours that group or others may
    /// read ([`KeyError::Shared`]).
    pub fn load(path: &Path) -> Result<Self, KeyError> {
        let read = |source| KeyError::Read {
            path: path.to_path_buf(),
            source,
        };
        if let Some(mode) = private::shared_mode(path).map_err(read)?
            && private::owned_by_us(path).map_err(read)?
        {
            return Err(KeyError::Shared {
                path: path.to_path_buf(),
                mode,
            });
        }
        Self::read(path)
    }

    /// Reads a key file without judging its mode (the master's own, which it keeps
    /// private itself).
    pub fn read(path: &Path) -> Result<Self, KeyError> {
        let text = std::fs::read_to_string(path).map_err(|source| KeyError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text).map_err(|reason| KeyError::Malformed {
            path: path.to_path_buf(),
            reason,
        })
    }

    /// Parses a key file's text: the key's line, then at most a `tls-pin` line; blank
    /// lines are ignored.
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty());
        let Some((_, first)) = lines.next() else {
            return Key::from_hex("").map(|key| Self { key, pin: None });
        };
        let key = Key::from_hex(first)?;
        let mut pin = None;
        for (n, line) in lines {
            match line.strip_prefix(PIN_PREFIX) {
                Some(hex) if pin.is_none() => {
                    pin = Some(Pin::parse(hex).map_err(|e| format!("line {n}: {e}"))?)
                }
                Some(_) => return Err(format!("line {n}: a second tls-pin line")),
                None => {
                    return Err(format!(
                        "line {n}: expected `{PIN_PREFIX}HEX` after the key, found {line:?}"
                    ));
                }
            }
        }
        Ok(Self { key, pin })
    }

    /// The file's text, as [`KeyFile::parse`] reads it.
    pub fn to_text(&self) -> String {
        let mut text = format!("{}\n", self.key.to_hex());
        if let Some(pin) = self.pin {
            text.push_str(&format!("{PIN_PREFIX}{pin}\n"));
        }
        text
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_key_file_holds_the_key_and_maybe_the_pin_and_old_files_still_load() {
        let key = Key::generate().unwrap();
        let pin = Pin::of(b"a certificate");
        let old = KeyFile::parse(&format!("{}\n", key.to_hex())).unwrap();
        assert_eq!(
            old,
            KeyFile {
                key: key.clone(),
                pin: None
            }
        );
        let new = KeyFile {
            key: key.clone(),
            pin: Some(pin),
        };
        assert_eq!(KeyFile::parse(&new.to_text()).unwrap(), new);
        assert_eq!(
            new.to_text().lines().nth(1),
            Some(&*format!("tls-pin {pin}"))
        );
        let bad = format!("{}\npin {pin}\n", key.to_hex());
        let e = KeyFile::parse(&bad).unwrap_err();
        assert!(e.starts_with("line 2: expected `tls-pin HEX`"), "{e}");
        let e = KeyFile::parse(&format!("{}\ntls-pin 12\n", key.to_hex())).unwrap_err();
        assert!(e.starts_with("line 2: TLS pin \"12\""), "{e}");
        assert!(KeyFile::parse("").unwrap_err().contains("64 hex digits"));
    }

    #[test]
    fn a_missing_or_damaged_file_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("nope.key");
        let e = KeyFile::load(&missing).unwrap_err().to_string();
        assert!(e.starts_with("key file ") && e.contains("nope.key"), "{e}");
        let damaged = dir.path().join("bad.key");
        private::write(&damaged, "not a key").unwrap();
        let e = KeyFile::load(&damaged).unwrap_err().to_string();
        assert!(e.contains("bad.key") && e.contains("64 hex digits"), "{e}");
    }

    #[cfg(unix)]
    #[test]
    fn a_key_file_others_may_read_is_refused_with_the_chmod_that_fixes_it() {
        use std::os::unix::fs::PermissionsExt as _;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("worker.key");
        let file = KeyFile {
            key: Key::generate().unwrap(),
            pin: None,
        };
        private::write(&path, file.to_text()).unwrap();
        assert_eq!(KeyFile::load(&path).unwrap(), file);
        for mode in [0o644, 0o640, 0o604, 0o620] {
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(mode)).unwrap();
            let e = KeyFile::load(&path).unwrap_err().to_string();
            let fix = format!("chmod 600 {}", path.display());
            assert!(
                e.contains(&format!("{:04o}", mode)) && e.contains(&fix),
                "{mode:o}: {e}"
            );
            assert_eq!(
                KeyFile::read(&path).unwrap(),
                file,
                "the master reads its own"
            );
        }
    }
}
