//! Entry points for the fuzz targets (`fuzz/`) and their regression tests: the wire's
//! decoders and the handshake fed arbitrary bytes. Not an API to build on.
//!
//! Each function must return, whatever the bytes: no panic, no unbounded allocation,
//! no hang. The regression tests under `protocol/testdata/fuzz/` run the inputs the
//! fuzzers found through these same functions.

use bytes::BytesMut;
use serde::Serialize;
use serde::de::DeserializeOwned;
use tokio::io::AsyncWriteExt as _;
use tokio_util::codec::{Decoder, Encoder};

use crate::auth::Key;
use crate::handshake::{self, HANDSHAKE_MAX_FRAME};
use crate::{
    ClientToMaster, FrameCodec, Hello, HelloReply, MasterToClient, MasterToWorker, Proof,
    WorkerToMaster,
};

/// Largest frame the fuzzed decoders accept: small, so that a header cannot make a
/// run allocate much.
const FUZZ_MAX_FRAME: usize = 1 << 16;

/// Decodes every frame in `data` as `T`, re-encoding each message that decodes.
fn decode_all<T: DeserializeOwned + Serialize>(data: &[u8]) {
    let mut codec = FrameCodec::<T, T>::new(FUZZ_MAX_FRAME);
    let mut buf = BytesMut::from(data);
    while let Ok(Some(msg)) = codec.decode(&mut buf) {
        let mut out = BytesMut::new();
        // A message that decoded fits the same maximum again, or is refused cleanly.
        let _ = codec.encode(msg, &mut out);
    }
}

/// The messages of type `T` at the start of `data`, read as a stream of frames up to
/// the first that does not decode (for fuzz targets beyond this crate's).
pub fn messages<T: DeserializeOwned + Serialize>(data: &[u8]) -> Vec<T> {
    let mut codec = FrameCodec::<T, T>::new(FUZZ_MAX_FRAME);
    let mut buf = BytesMut::from(data);
    std::iter::from_fn(|| codec.decode(&mut buf).ok().flatten()).collect()
}

/// `data` as a stream of frames, decoded as each message type of the protocol.
pub fn frames(data: &[u8]) {
    decode_all::<WorkerToMaster>(data);
    decode_all::<MasterToWorker>(data);
    decode_all::<ClientToMaster>(data);
    decode_all::<MasterToClient>(data);
    decode_all::<Hello>(data);
    decode_all::<HelloReply>(data);
    decode_all::<Proof>(data);
}

/// One handshake with `data` as everything the other side says: the first byte picks
/// the side under test (even: the master admitting a peer; odd: a peer offering to a
/// master), the rest is the other side's bytes, after which it closes its writing half.
pub fn handshake(data: &[u8]) {
    let Some((&side, rest)) = data.split_first() else {
        return;
    };
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_time()
        .build()
        .expect("a current-thread runtime");
    let key = Key::from_bytes([7; 32]);
    rt.block_on(async {
        // Room for everything either side writes, so that no write waits on a reader.
        let cap = 2 * HANDSHAKE_MAX_FRAME + rest.len();
        let (mut other, ours) = tokio::io::duplex(cap);
        let _ = other.write_all(rest).await;
        let _ = other.shutdown().await;
        if side % 2 == 0 {
            let _ = handshake::admit(ours, |_| key).await;
        } else {
            let role = if side & 2 == 0 {
                crate::Role::Worker
            } else {
                crate::Role::Client
            };
            let _ = handshake::offer(ours, role, "fuzz", &key).await;
        }
        drop(other);
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every input the fuzzers kept (crashes found and fixed, and seeds) in
    /// `testdata/fuzz/<target>/` goes through its target again.
    fn replay(target: &str, run: fn(&[u8])) {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("testdata/fuzz")
            .join(target);
        let mut n = 0;
        for entry in std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
            let path = entry.unwrap().path();
            run(&std::fs::read(&path).unwrap());
            n += 1;
        }
        assert!(n > 0, "no inputs in {}", dir.display());
    }

    #[test]
    fn kept_frame_inputs_decode_without_panicking() {
        replay("frame", frames);
    }

    #[test]
    fn kept_handshake_inputs_end_without_panicking() {
        replay("handshake", handshake);
    }

    #[test]
    fn a_valid_hello_then_garbage_ends_the_masters_handshake() {
        let hello = crate::frame::encode_frame(
            &Hello::with_nonce(crate::Role::Worker, "w", [1; 32]),
            HANDSHAKE_MAX_FRAME,
        )
        .unwrap();
        let mut input = vec![0u8];
        input.extend_from_slice(&hello);
        input.extend_from_slice(&[0, 0, 0, 32, 1, 2, 3]);
        handshake(&input);
    }
}
