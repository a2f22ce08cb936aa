//! A client connection to a master: what the CLI and the tests use.
//!
//! Connects (over TLS to the pinned certificate, unless told to speak plain TCP), says
//! hello, proves it holds the client key and checks that the master holds it too (and
//! the master's versions), then sends one request at a time and waits for its one reply.

use std::path::Path;

use futures::{SinkExt, StreamExt};
use rayfarm_protocol::handshake::{self, HandshakeError};
use rayfarm_protocol::{
    ClientToMaster, DEFAULT_MAX_FRAME, FrameCodec, ImageKind, JobId, Key, KeyError, KeyFile,
    MasterToClient, Role,
};
use tokio::net::TcpStream;
use tokio_util::codec::Framed;

use rayfarm_protocol::tls::{BoxStream, Pin};

/// Why a client request failed.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// No connection.
    #[error("cannot reach the master at {addr}: {source}")]
    Connect {
        /// The address tried.
        addr: String,
        /// Why.
        source: std::io::Error,
    },
    /// A version mismatch or a bad key, either side's verdict; or the master's refusal
    /// of a request (an unknown job, one not done).
    #[error("{0}")]
    Refused(String),
    /// The connection broke or a frame was bad.
    #[error("talking to the master: {0}")]
    Wire(String),
    /// The key file is missing, damaged or readable by others.
    #[error(transparent)]
    KeyFile(#[from] KeyError),
    /// Neither a pin for TLS nor leave to speak plain TCP ([`rayfarm_protocol::tls::NO_PIN`]).
    #[error("{0}")]
    NoLink(&'static str),
}

/// An open client connection.
pub struct Client {
    conn: Framed<BoxStream, FrameCodec<MasterToClient, ClientToMaster>>,
}

impl std::fmt::Debug for Client {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Client")
    }
}

impl Client {
    /// Connects as a user given the master's `client.key` at `key_file` does: over TLS to
    /// the certificate the file pins (or `tls_pin`, which wins), or over plain TCP with
    /// `insecure_plaintext`; a key file group or others may read is refused.
    pub async fn connect_key_file(
        addr: &str,
        key_file: &Path,
        tls_pin: Option<Pin>,
        insecure_plaintext: bool,
    ) -> Result<Self, ClientError> {
        let file = KeyFile::load(key_file)?;
        let link = rayfarm_protocol::tls::link(tls_pin.or(file.pin), insecure_plaintext)
            .map_err(ClientError::NoLink)?;
        Self::connect_with(addr, &file.key, link).await
    }

    /// Connects and completes the handshake, proving `key` (the master's `client.key`):
    /// over TLS to the master whose certificate is `tls` (its `tls.pin`), or over plain
    /// TCP when `None`.
    pub async fn connect_with(
        addr: &str,
        key: &Key,
        tls: Option<Pin>,
    ) -> Result<Self, ClientError> {
        let socket = TcpStream::connect(addr)
            .await
            .map_err(|source| ClientError::Connect {
                addr: addr.to_string(),
                source,
            })?;
        let _ = socket.set_nodelay(true);
        let stream: BoxStream = match tls {
            None => Box::new(socket),
            Some(pin) => Box::new(
                rayfarm_protocol::tls::connect(socket, pin)
                    .await
                    .map_err(|e| ClientError::Refused(format!("TLS to {addr}: {e}")))?,
            ),
        };
        Self::handshake(stream, key).await
    }

    /// The handshake over an open stream (TCP or TLS).
    pub(crate) async fn handshake(stream: BoxStream, key: &Key) -> Result<Self, ClientError> {
        let hs = handshake::offer(stream, Role::Client, "rayfarm", key)
            .await
            .map_err(|e| match e {
                HandshakeError::Refused(m) => ClientError::Refused(m),
                e @ HandshakeError::Busy(_) => ClientError::Refused(e.to_string()),
                HandshakeError::Wire(m) => ClientError::Wire(m),
            })?;
        Ok(Self {
            conn: hs.map_codec(|_| FrameCodec::new(DEFAULT_MAX_FRAME)),
        })
    }

    /// Fetches a finished job's image `file` part by part into `out`; returns its size.
    /// Errors name the master's refusal or the part that does not fit.
    pub async fn fetch(
        &mut self,
        job: JobId,
        file: ImageKind,
        out: &mut impl std::io::Write,
    ) -> Result<u64, ClientError> {
        let mut offset = 0;
        loop {
            match self
                .request(ClientToMaster::Fetch { job, file, offset })
                .await?
            {
                MasterToClient::ImagePart {
                    total,
                    offset: at,
                    bytes,
                    ..
                } if at == offset && offset + bytes.len() as u64 <= total => {
                    if bytes.is_empty() && offset < total {
                        return Err(ClientError::Wire(format!(
                            "job {job}: an empty part at {offset} of {total} bytes"
                        )));
                    }
                    out.write_all(&bytes).map_err(|e| {
                        ClientError::Wire(format!("writing job {job}'s image: {e}"))
                    })?;
                    offset += bytes.len() as u64;
                    if offset == total {
                        return Ok(total);
                    }
                }
                MasterToClient::Error { message } => return Err(ClientError::Refused(message)),
                other => {
                    return Err(ClientError::Wire(format!(
                        "job {job}: unexpected answer to a fetch at {offset}: {other:?}"
                    )));
                }
            }
        }
    }

    /// Sends one request and returns its reply.
    pub async fn request(&mut self, req: ClientToMaster) -> Result<MasterToClient, ClientError> {
        self.conn
            .send(req)
            .await
            .map_err(|e| ClientError::Wire(e.to_string()))?;
        match self.conn.next().await {
            Some(Ok(r)) => Ok(r),
            Some(Err(e)) => Err(ClientError::Wire(e.to_string())),
            None => Err(ClientError::Wire("the master closed the connection".into())),
        }
    }
}
