//! The handshake: the first frame each way on every connection.
//!
//! The peer (worker or client) sends [`Hello`]; the master answers [`HelloReply`].
//! Both sides compare versions: a master refuses a peer whose protocol or renderer
//! differs, naming both versions, and a peer refuses a master's welcome the same way
//! (so an old master that accepts anything is still caught). Renderer versions must
//! match exactly because workers' blocks are merged into one film: two renderers
//! that differ in one bit would make the image depend on which node drew what.

use serde::{Deserialize, Serialize};

/// Version of the message set. Bumped whenever any message changes shape.
pub const PROTOCOL_VERSION: u32 = 5;

/// Version of the renderer whose blocks may be merged together. The workspace
/// shares one version number, so this tracks `rayfarm-core`'s.
pub const RENDERER_VERSION: &str = concat!("rayfarm-core ", env!("CARGO_PKG_VERSION"));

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
}

impl Hello {
    /// A hello carrying this build's versions.
    pub fn new(role: Role, name: impl Into<String>) -> Self {
        Self {
            protocol: PROTOCOL_VERSION,
            renderer: RENDERER_VERSION.to_string(),
            role,
            name: name.into(),
        }
    }
}

/// Master → peer, the answer to [`Hello`].
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum HelloReply {
    /// Accepted; the master's own versions so the peer can check them too.
    Welcome {
        /// The master's [`PROTOCOL_VERSION`].
        protocol: u32,
        /// The master's [`RENDERER_VERSION`].
        renderer: String,
    },
    /// Refused; the master closes the connection after sending this.
    Refused {
        /// Human-readable reason naming both sides' versions.
        reason: String,
    },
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
        remote_renderer: remote_renderer.to_string(),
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

#[cfg(test)]
mod tests {
    use super::*;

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
