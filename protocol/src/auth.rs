//! Keys and the proofs of holding one: the cryptography of the handshake.
//!
//! The farm has two shared secrets, one per [`Role`]: the worker key and the client key,
//! 32 random bytes each, kept as 64 hex digits in a file (the master writes both into its
//! data dir on first start). A key never crosses the wire: each side proves it holds the
//! role's key by an HMAC-SHA256 over the handshake's transcript (both sides' fresh nonces,
//! the peer's versions, role and name), with a label per side so that the master's proof
//! can never be replayed as a peer's. Proofs are compared in constant time.
//!
//! This module owns keys, nonces and proofs; it opens no sockets. The exchange of frames
//! is [`crate::handshake`]'s, the key file's format [`crate::key_file`]'s.

use std::path::PathBuf;

use hmac::{Hmac, Mac as _};
use sha2::Sha256;

use crate::handshake::{Hello, Role};

/// Bytes of a key.
pub const KEY_LEN: usize = 32;

/// A fresh random challenge, one per side per connection.
pub type Nonce = [u8; 32];

/// An HMAC-SHA256 tag: the proof of holding a key.
pub type Tag = [u8; 32];

/// Who computes a proof: labels keep the master's and the peer's proofs apart.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// The master, answering the peer's nonce.
    Master,
    /// The worker or client, answering the master's nonce.
    Peer,
}

impl Side {
    fn label(self) -> &'static [u8] {
        match self {
            Side::Master => b"rayfarm-auth-v1 master proof\0",
            Side::Peer => b"rayfarm-auth-v1 peer proof\0",
        }
    }
}

/// A role's shared secret. `Debug` shows no byte of it.
#[derive(Clone, PartialEq, Eq)]
pub struct Key([u8; KEY_LEN]);

impl std::fmt::Debug for Key {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Key(…)")
    }
}

/// Why a key could not be had. Each names the file.
#[derive(Debug, thiserror::Error)]
pub enum KeyError {
    /// The file could not be read (missing, unreadable).
    #[error("key file {}: {source}", path.display())]
    Read {
        /// The key file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file does not hold a key ([`crate::KeyFile::parse`]).
    #[error("key file {}: {reason}", path.display())]
    Malformed {
        /// The key file.
        path: PathBuf,
        /// What is wrong with its contents.
        reason: String,
    },
    /// The file is ours and group or others may read it: a key others can read is a key
    /// others may have.
    #[error(
        "key file {}: mode {mode:04o} lets group or others read it (ssh refuses such a \
         key too): run `chmod 600 {}`",
        path.display(),
        path.display()
    )]
    Shared {
        /// The key file.
        path: PathBuf,
        /// Its permission bits.
        mode: u32,
    },
    /// The operating system's random source failed.
    #[error("no randomness for a new key: {0}")]
    Random(String),
}

impl Key {
    /// A new random key.
    pub fn generate() -> Result<Self, KeyError> {
        let mut k = [0u8; KEY_LEN];
        getrandom::fill(&mut k).map_err(|e| KeyError::Random(e.to_string()))?;
        Ok(Self(k))
    }

    /// A key from its bytes (tests, and keys kept elsewhere than in a file).
    pub fn from_bytes(bytes: [u8; KEY_LEN]) -> Self {
        Self(bytes)
    }

    /// The key's bytes (for parsers of other 32-byte hex values).
    pub(crate) fn bytes(&self) -> [u8; KEY_LEN] {
        self.0
    }

    /// The key as 64 lowercase hex digits, as its file holds it.
    pub fn to_hex(&self) -> String {
        self.0.iter().map(|b| format!("{b:02x}")).collect()
    }

    /// Parses 64 hex digits (surrounding white space ignored).
    pub fn from_hex(text: &str) -> Result<Self, String> {
        let t = text.trim();
        if t.len() != 2 * KEY_LEN {
            return Err(format!(
                "expected {} hex digits, found {} characters",
                2 * KEY_LEN,
                t.len()
            ));
        }
        let mut k = [0u8; KEY_LEN];
        for (i, pair) in t.as_bytes().chunks(2).enumerate() {
            let digit = |c: u8| (c as char).to_digit(16);
            match (digit(pair[0]), digit(pair[1])) {
                (Some(h), Some(l)) => k[i] = (h * 16 + l) as u8,
                _ => return Err(format!("character {} is not a hex digit", 2 * i + 1)),
            }
        }
        Ok(Self(k))
    }

    /// This key's proof, by `side`, over `transcript`.
    pub fn prove(&self, side: Side, transcript: &[u8]) -> Tag {
        self.mac(side, transcript).finalize().into_bytes().into()
    }

    /// Whether `tag` is this key's proof by `side` over `transcript`; constant time.
    pub fn verify(&self, side: Side, transcript: &[u8], tag: &Tag) -> bool {
        self.mac(side, transcript).verify_slice(tag).is_ok()
    }

    fn mac(&self, side: Side, transcript: &[u8]) -> Hmac<Sha256> {
        let mut m = Hmac::<Sha256>::new_from_slice(&self.0).expect("HMAC takes any key length");
        m.update(side.label());
        m.update(transcript);
        m
    }
}

/// A fresh nonce from the operating system's random source.
pub fn fresh_nonce() -> std::io::Result<Nonce> {
    let mut n = [0u8; 32];
    getrandom::fill(&mut n).map_err(|e| std::io::Error::other(e.to_string()))?;
    Ok(n)
}

/// What both proofs cover: the peer's whole hello (versions, role, name, its nonce) and
/// the master's nonce. A proof made for one connection is worthless on any other.
pub fn transcript(hello: &Hello, master_nonce: &Nonce) -> Vec<u8> {
    let mut t = postcard::to_stdvec(hello).expect("a Hello always serialises");
    t.push(match hello.role {
        Role::Worker => b'W',
        Role::Client => b'C',
    });
    t.extend_from_slice(master_nonce);
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(b: u8) -> Key {
        Key::from_bytes([b; KEY_LEN])
    }

    #[test]
    fn a_proof_verifies_only_with_the_same_key_side_and_transcript() {
        let k = key(7);
        let tag = k.prove(Side::Peer, b"transcript");
        assert!(k.verify(Side::Peer, b"transcript", &tag));
        assert!(!key(8).verify(Side::Peer, b"transcript", &tag), "other key");
        assert!(!k.verify(Side::Master, b"transcript", &tag), "other side");
        assert!(
            !k.verify(Side::Peer, b"transcripT", &tag),
            "other transcript"
        );
        let mut flipped = tag;
        flipped[31] ^= 1;
        assert!(!k.verify(Side::Peer, b"transcript", &flipped));
    }

    #[test]
    fn hex_round_trips_and_bad_hex_is_named() {
        let k = Key::generate().unwrap();
        assert_eq!(Key::from_hex(&format!("  {}\n", k.to_hex())).unwrap(), k);
        assert_ne!(Key::generate().unwrap(), k, "two keys are not equal");
        assert!(Key::from_hex("abcd").unwrap_err().contains("64 hex digits"));
        let bad = format!("{}zz", &k.to_hex()[..62]);
        assert!(Key::from_hex(&bad).unwrap_err().contains("character 63"));
    }

    #[test]
    fn the_transcript_binds_both_nonces_and_the_hello() {
        let hello = Hello::with_nonce(Role::Worker, "w", [1; 32]);
        let a = transcript(&hello, &[2; 32]);
        assert_ne!(a, transcript(&hello, &[3; 32]));
        assert_ne!(
            a,
            transcript(&Hello::with_nonce(Role::Worker, "w", [4; 32]), &[2; 32])
        );
        assert_ne!(
            a,
            transcript(&Hello::with_nonce(Role::Client, "w", [1; 32]), &[2; 32])
        );
        assert_ne!(
            a,
            transcript(&Hello::with_nonce(Role::Worker, "x", [1; 32]), &[2; 32])
        );
    }

    #[test]
    fn debug_never_shows_the_key() {
        let k = key(0xab);
        assert!(!format!("{k:?}").contains("ab"));
    }
}
