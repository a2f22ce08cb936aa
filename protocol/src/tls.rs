//! TLS between the master and its peers, on unless both ends are told
//! `--insecure-plaintext`, with the master's certificate pinned.
//!
//! The master has one self-signed certificate (made in its data dir on first start); a
//! peer trusts exactly the certificate whose SHA-256 fingerprint it was given ([`Pin`]),
//! and no certificate authority. The master writes the pin into the key files it hands
//! out ([`crate::KeyFile`]), so a peer given its key file has it. The handshake that
//! follows TLS is the same as over plain TCP: TLS hides and protects the traffic, the
//! keys say who may talk.
//!
//! This module owns the pin, the peer's choice of link ([`link`]), its verifier and its
//! connector; the master's side (making and loading the certificate) is
//! `rayfarm_master::tls`. The cryptography is rustls's, with the *ring* provider.

use std::sync::Arc;

use rustls::client::danger::{HandshakeSignatureValid, ServerCertVerified, ServerCertVerifier};
use rustls::crypto::{CryptoProvider, WebPkiSupportedAlgorithms};
use rustls::pki_types::{CertificateDer, ServerName, UnixTime};
use rustls::{AlertDescription, DigitallySignedStruct, SignatureScheme};
use sha2::{Digest as _, Sha256};
use tokio::io::{AsyncRead, AsyncWrite};

/// The name a peer asks for: the master's certificate is made for it, though only
/// the pin is checked.
pub const SERVER_NAME: &str = "rayfarm-master";

/// The SHA-256 fingerprint of the master's certificate (DER): what a peer trusts.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct Pin(pub [u8; 32]);

impl std::fmt::Debug for Pin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Pin({self})")
    }
}

impl std::fmt::Display for Pin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for b in self.0 {
            write!(f, "{b:02x}")?;
        }
        Ok(())
    }
}

impl Pin {
    /// The fingerprint of a certificate in DER.
    pub fn of(cert_der: &[u8]) -> Self {
        Self(Sha256::digest(cert_der).into())
    }

    /// Parses 64 hex digits, optionally after `sha256:` and with `:` between bytes (as
    /// `openssl x509 -fingerprint -sha256` prints them).
    pub fn parse(text: &str) -> Result<Self, String> {
        let t = text.trim();
        let t = t.strip_prefix("sha256:").unwrap_or(t);
        let hex: String = t.chars().filter(|&c| c != ':').collect();
        let key = crate::Key::from_hex(&hex)
            .map_err(|e| format!("TLS pin {t:?}: {e} (the master's tls.pin holds it)"))?;
        Ok(Self(key.bytes()))
    }
}

impl Pin {
    /// A command-line value: the hex digits, or the path of a file holding them.
    pub fn from_arg(arg: &str) -> Result<Self, String> {
        match Self::parse(arg) {
            Ok(p) => Ok(p),
            Err(e) => match std::fs::read_to_string(arg) {
                Ok(text) => Self::parse(&text).map_err(|e| format!("{arg}: {e}")),
                Err(_) => Err(e),
            },
        }
    }
}

/// Why a peer has no link: TLS needs a pin, and plain TCP must be asked for.
pub const NO_PIN: &str = "no TLS pin for the master: give this peer the master's key file \
     again (it holds the pin of the master's certificate), or --tls-pin (the master's \
     tls.pin); --insecure-plaintext on both ends turns TLS off";

/// The link a peer opens: `Some(pin)`, TLS to the certificate with that fingerprint (its
/// key file's, or one given on its own), or `None`, plain TCP, only when the peer was
/// told `insecure_plaintext`. Without either there is no link: [`NO_PIN`].
pub fn link(pin: Option<Pin>, insecure_plaintext: bool) -> Result<Option<Pin>, &'static str> {
    match (insecure_plaintext, pin) {
        (true, _) => Ok(None),
        (false, Some(pin)) => Ok(Some(pin)),
        (false, None) => Err(NO_PIN),
    }
}

/// A connection's byte stream: plain TCP, or TLS over it.
pub trait Stream: AsyncRead + AsyncWrite + Unpin + Send {}
impl<T: AsyncRead + AsyncWrite + Unpin + Send> Stream for T {}

/// A stream of either kind, for the code after the handshake.
pub type BoxStream = Box<dyn Stream>;

/// The peer's TLS settings: trust the certificate with this fingerprint, nothing else.
pub fn client_config(pin: Pin) -> Arc<rustls::ClientConfig> {
    let provider = provider();
    let verifier = PinVerifier {
        pin,
        algorithms: provider.signature_verification_algorithms,
    };
    let config = rustls::ClientConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .expect("ring supports the default protocol versions")
        .dangerous()
        .with_custom_certificate_verifier(Arc::new(verifier))
        .with_no_client_auth();
    Arc::new(config)
}

/// Wraps `stream` in TLS to the master whose certificate has fingerprint `pin`. A
/// different certificate is an error saying both fingerprints; a master started with
/// `--insecure-plaintext` (which answers a TLS hello with a `protocol_version` alert) one
/// saying so. Both are `InvalidData`: trying again meets the same.
pub async fn connect<S>(stream: S, pin: Pin) -> std::io::Result<tokio_rustls::client::TlsStream<S>>
where
    S: AsyncRead + AsyncWrite + Unpin,
{
    let name = ServerName::try_from(SERVER_NAME).expect("a valid DNS name");
    tokio_rustls::TlsConnector::from(client_config(pin))
        .connect(name, stream)
        .await
        .map_err(|e| {
            let alert = e.get_ref().and_then(|i| i.downcast_ref::<rustls::Error>());
            if alert
                == Some(&rustls::Error::AlertReceived(
                    AlertDescription::ProtocolVersion,
                ))
            {
                std::io::Error::new(
                    std::io::ErrorKind::InvalidData,
                    "the master does not speak TLS (it refused the TLS hello; it was started \
                     with --insecure-plaintext): give this peer --insecure-plaintext too, or \
                     start the master without it",
                )
            } else {
                e
            }
        })
}

/// Accepts exactly the pinned certificate; checks the handshake's signatures with it.
#[derive(Debug)]
struct PinVerifier {
    pin: Pin,
    algorithms: WebPkiSupportedAlgorithms,
}

impl ServerCertVerifier for PinVerifier {
    fn verify_server_cert(
        &self,
        end_entity: &CertificateDer<'_>,
        _intermediates: &[CertificateDer<'_>],
        _server_name: &ServerName<'_>,
        _ocsp_response: &[u8],
        _now: UnixTime,
    ) -> Result<ServerCertVerified, rustls::Error> {
        let got = Pin::of(end_entity);
        if got == self.pin {
            Ok(ServerCertVerified::assertion())
        } else {
            Err(rustls::Error::General(format!(
                "the master's certificate has fingerprint {got}, not the pinned {}",
                self.pin
            )))
        }
    }

    fn verify_tls12_signature(
        &self,
        message: &[u8],
        cert: &CertificateDer<'_>,
        dss: &DigitallySignedStruct,
    ) -> Result<HandshakeSignatureValid, rustls::Error> {
        rustls::crypto::verify_tls12_signature(message, cert, dss, &self.algorithms)
    }

    fn verify_tls13_signature(
        &self,
        message: &[u8],
        cert: &CertificateDer<'_>,
        dss: &DigitallySignedStruct,
    ) -> Result<HandshakeSignatureValid, rustls::Error> {
        rustls::crypto::verify_tls13_signature(message, cert, dss, &self.algorithms)
    }

    fn supported_verify_schemes(&self) -> Vec<SignatureScheme> {
        self.algorithms.supported_schemes()
    }
}

/// The provider both sides use: *ring*. rustls 0.23.48 deprecates it for want of
/// post-quantum key exchange; we keep it because aws-lc-rs, the alternative, is a large C
/// build on every fresh machine (CI's included), and a pinned office link is well served
/// by classical ECDHE. Switching is this one function.
#[allow(deprecated)]
pub fn provider() -> Arc<CryptoProvider> {
    Arc::new(rustls::crypto::ring::default_provider())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pins_parse_in_the_usual_spellings_and_name_bad_ones() {
        let p = Pin::of(b"a certificate");
        let hex = p.to_string();
        assert_eq!(Pin::parse(&hex), Ok(p));
        assert_eq!(Pin::parse(&format!("sha256:{hex}\n")), Ok(p));
        let colons: Vec<String> = p.0.iter().map(|b| format!("{b:02X}")).collect();
        assert_eq!(Pin::parse(&colons.join(":")), Ok(p));
        let e = Pin::parse("abc").unwrap_err();
        assert!(
            e.starts_with("TLS pin \"abc\"") && e.contains("tls.pin"),
            "{e}"
        );
    }
}
