//! The master's TLS certificate: TLS is on unless it is started `--insecure-plaintext`.
//!
//! With TLS on, the master makes a self-signed certificate on first start, in its data
//! dir: `tls-cert.der`, its private key `tls-key.der`, and `tls.pin`, the certificate's
//! SHA-256 fingerprint (all mode 0600), which is what workers and clients trust instead
//! of any certificate authority: the master writes it into the key files it hands out
//! ([`crate::keys`]), and `--tls-pin` gives it on its own. Later starts read them.
//! This module owns those files and the acceptor; the peer's side is
//! [`rayfarm_protocol::tls`].

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use rayfarm_protocol::private;
use rayfarm_protocol::tls::{Pin, SERVER_NAME, provider};
use rustls::pki_types::{CertificateDer, PrivateKeyDer, PrivatePkcs8KeyDer};

/// The certificate, DER.
pub const CERT_FILE: &str = "tls-cert.der";
/// Its private key, PKCS#8 DER, mode 0600.
pub const KEY_FILE: &str = "tls-key.der";
/// The certificate's fingerprint in hex: what to hand the peers.
pub const PIN_FILE: &str = "tls.pin";

/// Why the certificate could not be made or read; names the file.
#[derive(Debug, thiserror::Error)]
pub enum TlsError {
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The certificate could not be made, or rustls refused it.
    #[error("TLS certificate in {}: {message}", dir.display())]
    Certificate {
        /// The data dir.
        dir: PathBuf,
        /// What went wrong.
        message: String,
    },
}

/// The master's TLS side: its acceptor and the pin peers must be given.
#[derive(Clone)]
pub struct MasterTls {
    /// Wraps accepted sockets.
    pub acceptor: tokio_rustls::TlsAcceptor,
    /// The certificate's fingerprint.
    pub pin: Pin,
}

impl std::fmt::Debug for MasterTls {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MasterTls").field("pin", &self.pin).finish()
    }
}

impl MasterTls {
    /// Reads the certificate in `data_dir`, making one on first start.
    pub fn load_or_create(data_dir: &Path) -> Result<Self, TlsError> {
        let cert_path = data_dir.join(CERT_FILE);
        let key_path = data_dir.join(KEY_FILE);
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| TlsError::Io { path, source }
        };
        let bad = |message: String| TlsError::Certificate {
            dir: data_dir.to_path_buf(),
            message,
        };
        if !cert_path.exists() {
            let made = rcgen::generate_simple_self_signed(vec![SERVER_NAME.to_string()])
                .map_err(|e| bad(e.to_string()))?;
            write_private(&key_path, &made.signing_key.serialize_der()).map_err(io(&key_path))?;
            write_private(&cert_path, made.cert.der()).map_err(io(&cert_path))?;
            tracing::info!(path = %cert_path.display(), "made a TLS certificate");
        }
        let cert = std::fs::read(&cert_path).map_err(io(&cert_path))?;
        let key = std::fs::read(&key_path).map_err(io(&key_path))?;
        let pin = Pin::of(&cert);
        let pin_path = data_dir.join(PIN_FILE);
        private::write(&pin_path, format!("{pin}\n")).map_err(io(&pin_path))?;
        let config = rustls::ServerConfig::builder_with_provider(provider())
            .with_safe_default_protocol_versions()
            .map_err(|e| bad(e.to_string()))?
            .with_no_client_auth()
            .with_single_cert(
                vec![CertificateDer::from(cert)],
                PrivateKeyDer::Pkcs8(PrivatePkcs8KeyDer::from(key)),
            )
            .map_err(|e| bad(e.to_string()))?;
        Ok(Self {
            acceptor: tokio_rustls::TlsAcceptor::from(Arc::new(config)),
            pin,
        })
    }
}

/// Writes a new file only its owner may read, synced.
fn write_private(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut f = private::create(path)?;
    f.write_all(bytes)?;
    f.sync_all()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_certificate_is_made_once_and_its_pin_written_beside_it() {
        let dir = tempfile::tempdir().unwrap();
        let a = MasterTls::load_or_create(dir.path()).unwrap();
        let b = MasterTls::load_or_create(dir.path()).unwrap();
        assert_eq!(a.pin, b.pin, "a restart keeps the certificate");
        let written = std::fs::read_to_string(dir.path().join(PIN_FILE)).unwrap();
        assert_eq!(Pin::parse(&written), Ok(a.pin));
        #[cfg(unix)]
        for file in [KEY_FILE, CERT_FILE, PIN_FILE] {
            use std::os::unix::fs::PermissionsExt as _;
            let mode = std::fs::metadata(dir.path().join(file))
                .unwrap()
                .permissions()
                .mode();
            assert_eq!(mode & 0o777, 0o600, "{file}");
        }
    }
}
