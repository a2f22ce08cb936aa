//! The handshake: the first frames each way on every connection.
//!
//! The peer (worker or client) sends [`Hello`] with a fresh nonce; the master answers
//! [`HelloReply::Challenge`] with its own nonce and its proof of holding the role's key;
//! the peer answers [`Proof`], its proof over the same transcript; the master ends with
//! [`HelloReply::Welcome`] or [`HelloReply::Refused`] (`bad key for role worker`). A key
//! never crosses the wire (see [`crate::auth`]), and the peer detects a master that does
//! not hold the key. What the master accepts from an unauthenticated peer is small: the
//! frames of the handshake are at most [`HANDSHAKE_MAX_FRAME`] bytes and the whole
//! exchange has one deadline ([`HANDSHAKE_TIMEOUT`], or the master's own through
//! [`admit_by`]), however slowly its bytes trickle in. A master may also answer a good
//! proof [`HelloReply::Busy`] instead of welcoming it (its caps count only peers that
//! proved their key).
//!
//! Both sides also compare versions: a master refuses a peer whose protocol or renderer
//! differs, naming both versions, and a peer refuses a master's reply the same way
//! (so an old master that accepts anything is still caught). Renderer versions must
//! match exactly because workers' blocks are merged into one film: two renderers
//! that differ in one bit would make the image depend on which node drew what.
//!
//! [`offer`] (the peer's side) and [`admit`] (the master's) drive the exchange over any
//! byte stream (TCP or TLS); they know nothing of what follows the handshake.

use std::time::Duration;

use futures::{SinkExt, StreamExt};
use serde::{Deserialize, Serialize};
use tokio::io::{AsyncRead, AsyncWrite};
use tokio_util::codec::Framed;

use crate::auth::{Key, Nonce, Side, Tag, fresh_nonce, transcript};
use crate::frame::FrameCodec;

/// Version of the message set. Bumped whenever any message changes shape.
pub const PROTOCOL_VERSION: u32 = 16;

/// Version of the renderer whose blocks may be merged together. The workspace
/// shares one version number, so this tracks `rayfarm-core`'s.
pub const RENDERER_VERSION: &str = concat!("rayfarm-core ", env!("CARGO_PKG_VERSION"));

/// Largest handshake frame either side accepts: a hello with a long name fits many
/// times over, and an unauthenticated peer can make the master buffer no more.
pub const HANDSHAKE_MAX_FRAME: usize = 4096;

/// Longest a handshake may take, on either side, before the connection is dropped.
pub const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(10);

/// Who is on the other end.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Role {
    /// A worker daemon: renders buckets.
    Worker,
    /// The CLI: submits, watches, cancels, fetches.
    Client,
}

/// Peer → master, the first frame on a connection.
///
/// Field order is frozen: `protocol` comes first so any future version can still
/// read it and refuse with a useful message.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Hello {
    /// [`PROTOCOL_VERSION`] of the sender.
    pub protocol: u32,
    /// [`RENDERER_VERSION`] of the sender.
    pub renderer: String,
    /// What the sender is.
    pub role: Role,
    /// Human name (worker `--name`, or the client's program name); informative only.
    pub name: String,
    /// The peer's fresh challenge, which the master's proof must answer.
    pub nonce: Nonce,
}

impl Hello {
    /// A hello carrying this build's versions and a fresh nonce.
    ///
    /// # Panics
    /// When the operating system has no randomness to give, which leaves nothing safe to do.
    pub fn new(role: Role, name: impl Into<String>) -> Self {
        let nonce = fresh_nonce().expect("the operating system's random source");
        Self::with_nonce(role, name, nonce)
    }

    /// A hello with a given nonce (tests, fuzzing).
    pub fn with_nonce(role: Role, name: impl Into<String>, nonce: Nonce) -> Self {
        Self {
            protocol: PROTOCOL_VERSION,
            renderer: RENDERER_VERSION.to_string(),
            role,
            name: name.into(),
            nonce,
        }
    }
}

/// Master → peer: the answers to [`Hello`] and to [`Proof`].
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum HelloReply {
    /// The answer to a good [`Proof`]: accepted; the master's own versions so the peer
    /// can check them too.
    Welcome {
        /// The master's [`PROTOCOL_VERSION`].
        protocol: u32,
        /// The master's [`RENDERER_VERSION`].
        renderer: String,
    },
    /// Refused; the master closes the connection after sending this.
    Refused {
        /// Human-readable reason: both sides' versions, or `bad key for role worker`.
        reason: String,
    },
    /// The master serves as many connections as it may (in total, or from the peer's
    /// address); sent instead of a challenge, then the connection is closed. Try later.
    Busy {
        /// Which cap, with its number.
        reason: String,
    },
    /// The answer to a [`Hello`] whose versions match: prove you hold the role's key.
    Challenge {
        /// The master's [`PROTOCOL_VERSION`].
        protocol: u32,
        /// The master's [`RENDERER_VERSION`].
        renderer: String,
        /// The master's fresh challenge, which the peer's [`Proof`] must answer.
        nonce: Nonce,
        /// The master's proof of holding the role's key, over the transcript.
        proof: Tag,
    },
}

/// Peer → master, the second frame: the peer's proof of holding its role's key,
/// over [`crate::auth::transcript`] of its hello and the master's nonce.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Proof {
    /// HMAC-SHA256 under the role's key.
    pub tag: Tag,
}

impl HelloReply {
    /// This build's welcome.
    pub fn welcome() -> Self {
        Self::Welcome {
            protocol: PROTOCOL_VERSION,
            renderer: RENDERER_VERSION.to_string(),
        }
    }
}

/// Two ends that may not talk. Displays both versions of whatever differs.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error(
    "version mismatch: {local_side} has protocol {local_protocol} and renderer \"{local_renderer}\", \
     {remote_side} has protocol {remote_protocol} and renderer \"{remote_renderer}\""
)]
pub struct VersionMismatch {
    /// "master", "worker" or "client": the side that detected it.
    pub local_side: &'static str,
    /// Our protocol version.
    pub local_protocol: u32,
    /// Our renderer version.
    pub local_renderer: String,
    /// The other side's role, as a word.
    pub remote_side: &'static str,
    /// Their protocol version.
    pub remote_protocol: u32,
    /// Their renderer version.
    pub remote_renderer: String,
}

/// Compares a remote side's versions with this build's.
pub fn check_versions(
    local_side: &'static str,
    remote_side: &'static str,
    remote_protocol: u32,
    remote_renderer: &str,
) -> Result<(), VersionMismatch> {
    if remote_protocol == PROTOCOL_VERSION && remote_renderer == RENDERER_VERSION {
        return Ok(());
    }
    Err(VersionMismatch {
        local_side,
        local_protocol: PROTOCOL_VERSION,
        local_renderer: RENDERER_VERSION.to_string(),
        remote_side,
        remote_protocol,
        // The peer wrote it: it goes to logs and terminals.
        remote_renderer: crate::text::escape_cut(remote_renderer, crate::text::MAX_NAME),
    })
}

impl Role {
    /// The role as a word for messages.
    pub fn word(self) -> &'static str {
        match self {
            Role::Worker => "worker",
            Role::Client => "client",
        }
    }
}

/// Why a handshake failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum HandshakeError {
    /// One side refused the other: versions differ or a key is wrong. Trying again
    /// will not help.
    #[error("{0}")]
    Refused(String),
    /// The connection broke, timed out, or carried something that is no handshake.
    #[error("handshake: {0}")]
    Wire(String),
    /// The master is at a connection cap: try again later.
    #[error("the master is busy: {0}")]
    Busy(String),
}

fn wire(e: impl std::fmt::Display) -> HandshakeError {
    HandshakeError::Wire(e.to_string())
}

/// A handshake's frames as one side sees them.
type Hs<S, In, Out> = Framed<S, FrameCodec<In, Out>>;

/// Reads one frame, or says why there is none.
async fn read<S, In, Out>(f: &mut Hs<S, In, Out>, what: &str) -> Result<In, HandshakeError>
where
    S: AsyncRead + AsyncWrite + Unpin,
    In: serde::de::DeserializeOwned,
{
    match f.next().await {
        Some(Ok(m)) => Ok(m),
        Some(Err(e)) => Err(wire(format!("reading the {what}: {e}"))),
        None => Err(wire(format!("closed before the {what}"))),
    }
}

/// The peer's side: says hello as `role`, checks the master's versions and its proof of
/// holding `key`, proves it holds `key` too, and reads the verdict. Returns the stream
/// with its read buffer, ready for the role's messages (`Framed::map_codec`).
pub async fn offer<S>(
    stream: S,
    role: Role,
    name: &str,
    key: &Key,
) -> Result<Hs<S, HelloReply, Proof>, HandshakeError>
where
    S: AsyncRead + AsyncWrite + Unpin,
{
    tokio::time::timeout(HANDSHAKE_TIMEOUT, offer_inner(stream, role, name, key))
        .await
        .map_err(|_| wire(format!("no answer within {HANDSHAKE_TIMEOUT:?}")))?
}

async fn offer_inner<S>(
    stream: S,
    role: Role,
    name: &str,
    key: &Key,
) -> Result<Hs<S, HelloReply, Proof>, HandshakeError>
where
    S: AsyncRead + AsyncWrite + Unpin,
{
    let me = role.word();
    let hello = Hello::new(role, name);
    let mut f = Framed::new(
        stream,
        FrameCodec::<HelloReply, Hello>::new(HANDSHAKE_MAX_FRAME),
    );
    f.send(hello.clone()).await.map_err(wire)?;
    let refused = |reason: String| HandshakeError::Refused(format!("the master refused: {reason}"));
    let versions = |protocol, renderer: &str| {
        check_versions(me, "master", protocol, renderer)
            .map_err(|e| HandshakeError::Refused(e.to_string()))
    };
    let (nonce, proof) = match read(&mut f, "master's challenge").await? {
        HelloReply::Challenge {
            protocol,
            renderer,
            nonce,
            proof,
        } => {
            versions(protocol, &renderer)?;
            (nonce, proof)
        }
        HelloReply::Refused { reason } => return Err(refused(reason)),
        HelloReply::Busy { reason } => return Err(HandshakeError::Busy(reason)),
        HelloReply::Welcome { protocol, renderer } => {
            versions(protocol, &renderer)?;
            return Err(HandshakeError::Refused(format!(
                "the master welcomed us without proving it holds the {me} key: \
                 not our master, or not one of this version"
            )));
        }
    };
    let t = transcript(&hello, &nonce);
    // Prove our side even when the master's proof is wrong, so that its verdict can say
    // whether it is our key that is wrong; a proof over its nonce gives it nothing else.
    let master_holds_key = key.verify(Side::Master, &t, &proof);
    let mut f = f.map_codec(|_| FrameCodec::<HelloReply, Proof>::new(HANDSHAKE_MAX_FRAME));
    f.send(Proof {
        tag: key.prove(Side::Peer, &t),
    })
    .await
    .map_err(wire)?;
    match read(&mut f, "master's verdict").await? {
        HelloReply::Welcome { protocol, renderer } => {
            versions(protocol, &renderer)?;
            if !master_holds_key {
                return Err(HandshakeError::Refused(format!(
                    "the master did not prove it holds the {me} key: not our master \
                     (an impostor, or one whose keys were made anew)"
                )));
            }
            Ok(f)
        }
        HelloReply::Refused { reason } => Err(refused(reason)),
        HelloReply::Busy { reason } => Err(HandshakeError::Busy(reason)),
        HelloReply::Challenge { .. } => Err(wire("a second challenge")),
    }
}

/// The master's side: reads the hello, refuses other versions, challenges the peer
/// with the key `key_for` gives its role, and welcomes it or refuses `bad key for role
/// worker`. Each refusal is sent to the peer and returned. Returns the peer's hello and
/// the stream with its read buffer. At most [`HANDSHAKE_TIMEOUT`] in all.
pub async fn admit<S, K>(
    stream: S,
    key_for: K,
) -> Result<(Hs<S, Proof, HelloReply>, Hello), HandshakeError>
where
    S: AsyncRead + AsyncWrite + Unpin,
    K: FnOnce(Role) -> Key,
{
    let deadline = tokio::time::Instant::now() + HANDSHAKE_TIMEOUT;
    let (f, hello, ()) = admit_by(stream, key_for, deadline, |_| Ok(())).await?;
    Ok((f, hello))
}

/// [`admit`] with the master's own `deadline` for the whole exchange, and a say before
/// the welcome: once the peer has proved its key, `place` gives what the peer holds
/// while connected (its place under the master's caps), or why there is none, which is
/// answered [`HelloReply::Busy`] and returned as [`HandshakeError::Busy`].
pub async fn admit_by<S, K, P, T>(
    stream: S,
    key_for: K,
    deadline: tokio::time::Instant,
    place: P,
) -> Result<(Hs<S, Proof, HelloReply>, Hello, T), HandshakeError>
where
    S: AsyncRead + AsyncWrite + Unpin,
    K: FnOnce(Role) -> Key,
    P: FnOnce(&Hello) -> Result<T, String>,
{
    let within = deadline.saturating_duration_since(tokio::time::Instant::now());
    tokio::time::timeout_at(deadline, admit_inner(stream, key_for, place))
        .await
        .map_err(|_| wire(format!("no handshake within {within:?}")))?
}

async fn admit_inner<S, K, P, T>(
    stream: S,
    key_for: K,
    place: P,
) -> Result<(Hs<S, Proof, HelloReply>, Hello, T), HandshakeError>
where
    S: AsyncRead + AsyncWrite + Unpin,
    K: FnOnce(Role) -> Key,
    P: FnOnce(&Hello) -> Result<T, String>,
{
    let mut f = Framed::new(
        stream,
        FrameCodec::<Hello, HelloReply>::new(HANDSHAKE_MAX_FRAME),
    );
    let hello = read(&mut f, "hello").await?;
    let mut f = f.map_codec(|_| FrameCodec::<Proof, HelloReply>::new(HANDSHAKE_MAX_FRAME));
    if let Err(mismatch) =
        check_versions("master", hello.role.word(), hello.protocol, &hello.renderer)
    {
        return Err(refuse(&mut f, mismatch.to_string()).await);
    }
    let key = key_for(hello.role);
    let nonce = fresh_nonce().map_err(wire)?;
    let t = transcript(&hello, &nonce);
    f.send(HelloReply::Challenge {
        protocol: PROTOCOL_VERSION,
        renderer: RENDERER_VERSION.to_string(),
        nonce,
        proof: key.prove(Side::Master, &t),
    })
    .await
    .map_err(wire)?;
    let proof = read(&mut f, "proof").await?;
    if !key.verify(Side::Peer, &t, &proof.tag) {
        let reason = format!("bad key for role {}", hello.role.word());
        return Err(refuse(&mut f, reason).await);
    }
    let held = match place(&hello) {
        Ok(held) => held,
        Err(reason) => {
            let _ = f
                .send(HelloReply::Busy {
                    reason: reason.clone(),
                })
                .await;
            return Err(HandshakeError::Busy(reason));
        }
    };
    f.send(HelloReply::welcome()).await.map_err(wire)?;
    Ok((f, hello, held))
}

/// Tells the peer why (best effort) and returns the refusal.
async fn refuse<S, In>(f: &mut Hs<S, In, HelloReply>, reason: String) -> HandshakeError
where
    S: AsyncRead + AsyncWrite + Unpin,
{
    let _ = f
        .send(HelloReply::Refused {
            reason: reason.clone(),
        })
        .await;
    HandshakeError::Refused(reason)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn keys() -> (Key, Key) {
        (Key::from_bytes([1; 32]), Key::from_bytes([2; 32]))
    }

    /// Runs both sides over an in-memory pipe: the peer as `role` with `peer_key`, the
    /// master giving `master_key` for every role.
    async fn run(
        role: Role,
        peer_key: Key,
        master_key: Key,
    ) -> (Result<(), HandshakeError>, Result<Hello, HandshakeError>) {
        let (a, b) = tokio::io::duplex(1 << 16);
        let peer = tokio::spawn(async move { offer(a, role, "n", &peer_key).await.map(|_| ()) });
        let master = admit(b, |_| master_key).await.map(|(_, h)| h);
        (peer.await.unwrap(), master)
    }

    #[tokio::test]
    async fn the_right_key_is_welcomed_on_both_sides() {
        let (k, _) = keys();
        let (peer, master) = run(Role::Worker, k.clone(), k).await;
        assert_eq!(peer, Ok(()));
        let hello = master.unwrap();
        assert_eq!((hello.role, hello.name.as_str()), (Role::Worker, "n"));
    }

    #[tokio::test]
    async fn a_wrong_peer_key_is_refused_naming_the_role() {
        let (k, other) = keys();
        let (peer, master) = run(Role::Worker, other, k).await;
        assert_eq!(
            peer,
            Err(HandshakeError::Refused(
                "the master refused: bad key for role worker".into()
            ))
        );
        assert_eq!(
            master.unwrap_err(),
            HandshakeError::Refused("bad key for role worker".into())
        );
    }

    #[tokio::test]
    async fn a_master_without_the_key_is_detected_by_the_peer() {
        // The impostor cannot prove the key; it welcomes anyone.
        let (k, other) = keys();
        let (a, b) = tokio::io::duplex(1 << 16);
        let impostor = tokio::spawn(async move {
            let mut f = Framed::new(b, FrameCodec::<Hello, HelloReply>::new(HANDSHAKE_MAX_FRAME));
            let _ = f.next().await;
            let _ = f
                .send(HelloReply::Challenge {
                    protocol: PROTOCOL_VERSION,
                    renderer: RENDERER_VERSION.into(),
                    nonce: [9; 32],
                    proof: other.prove(Side::Master, b"whatever"),
                })
                .await;
            let mut f = f.map_codec(|_| FrameCodec::<Proof, HelloReply>::new(HANDSHAKE_MAX_FRAME));
            let _ = f.next().await;
            let _ = f.send(HelloReply::welcome()).await;
        });
        let err = offer(a, Role::Client, "c", &k)
            .await
            .map(|_| ())
            .expect_err("refused");
        assert!(
            matches!(&err, HandshakeError::Refused(m) if m.contains("did not prove it holds the client key")),
            "{err}"
        );
        impostor.await.unwrap();
    }

    #[tokio::test]
    async fn garbage_instead_of_a_proof_is_a_wire_error_not_a_panic() {
        let (k, _) = keys();
        let (a, b) = tokio::io::duplex(1 << 16);
        let peer = tokio::spawn(async move {
            use tokio::io::AsyncWriteExt;
            let mut a = a;
            let hello = crate::frame::encode_frame(&Hello::new(Role::Worker, "x"), 4096).unwrap();
            a.write_all(&hello).await.unwrap();
            a.write_all(&[0, 0, 0, 2, 0xff, 0xff]).await.unwrap();
            a
        });
        let err = admit(b, |_| k).await.map(|_| ()).expect_err("refused");
        assert!(
            matches!(err, HandshakeError::Wire(ref m) if m.contains("reading the proof")),
            "{err}"
        );
        drop(peer.await.unwrap());
    }

    #[tokio::test]
    async fn a_good_proof_without_a_place_is_told_busy() {
        let (k, _) = keys();
        let (a, b) = tokio::io::duplex(1 << 16);
        let pk = k.clone();
        let peer = tokio::spawn(async move { offer(a, Role::Client, "c", &pk).await.map(|_| ()) });
        let deadline = tokio::time::Instant::now() + HANDSHAKE_TIMEOUT;
        let master = admit_by(
            b,
            |_| k,
            deadline,
            |h: &Hello| -> Result<(), String> { Err(format!("no room for {}", h.name)) },
        )
        .await
        .map(|_| ());
        assert_eq!(master, Err(HandshakeError::Busy("no room for c".into())));
        assert_eq!(
            peer.await.unwrap(),
            Err(HandshakeError::Busy("no room for c".into()))
        );
    }

    #[tokio::test]
    async fn a_trickled_hello_is_cut_at_the_deadline_of_the_whole_exchange() {
        let (k, _) = keys();
        let (a, b) = tokio::io::duplex(1 << 16);
        let hello = crate::frame::encode_frame(&Hello::new(Role::Worker, "slow"), 4096).unwrap();
        let trickle = tokio::spawn(async move {
            use tokio::io::AsyncWriteExt;
            let mut a = a;
            for byte in hello {
                if a.write_all(&[byte]).await.is_err() {
                    break;
                }
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        });
        let deadline = tokio::time::Instant::now() + Duration::from_millis(200);
        let err = admit_by(b, |_| k, deadline, |_| Ok(()))
            .await
            .map(|_| ())
            .expect_err("cut");
        assert!(
            matches!(&err, HandshakeError::Wire(m) if m.contains("no handshake within")),
            "{err}"
        );
        trickle.abort();
    }

    #[test]
    fn a_peers_renderer_string_is_escaped_in_the_mismatch() {
        let err = check_versions("master", "worker", PROTOCOL_VERSION, "x\u{1b}[2J\nforged")
            .unwrap_err()
            .to_string();
        assert!(err.contains(r#""x\u{1b}[2J\nforged""#), "{err}");
    }

    #[test]
    fn same_build_is_accepted() {
        let h = Hello::new(Role::Worker, "w");
        assert_eq!(
            check_versions("master", "worker", h.protocol, &h.renderer),
            Ok(())
        );
    }

    #[test]
    fn mismatch_names_both_versions() {
        let err = check_versions(
            "master",
            "worker",
            PROTOCOL_VERSION + 1,
            "rayfarm-core 9.9.9",
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.contains(&format!("protocol {PROTOCOL_VERSION}")),
            "{err}"
        );
        assert!(
            err.contains(&format!("protocol {}", PROTOCOL_VERSION + 1)),
            "{err}"
        );
        assert!(err.contains(RENDERER_VERSION), "{err}");
        assert!(err.contains("rayfarm-core 9.9.9"), "{err}");
    }

    #[test]
    fn renderer_alone_differing_is_refused() {
        assert!(
            check_versions(
                "worker",
                "master",
                PROTOCOL_VERSION,
                "rayfarm-core 0.0.0-other"
            )
            .is_err()
        );
    }

    #[test]
    fn protocol_version_is_the_first_bytes_of_a_hello() {
        // A future build must be able to read our version even if the rest changed.
        let bytes = postcard::to_stdvec(&Hello::new(Role::Client, "x")).unwrap();
        let (v, _): (u32, _) = postcard::take_from_bytes(&bytes).unwrap();
        assert_eq!(v, PROTOCOL_VERSION);
    }
}
