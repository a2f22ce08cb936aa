//! One worker connection: registration (within `register_timeout` of the welcome),
//! then messages both ways until either side ends it. The state changes live in
//! [`crate::state`]; this file moves frames, and refuses a block no honest render could
//! make ([`crate::validate::check_block`]) before it reaches the state. Assets asked for
//! wait in the state's queue for this worker and are sent one at a time, as the socket
//! takes them ([`crate::state::State::next_asset`]), never queued whole.

use std::sync::Arc;
use std::time::Duration;

use futures::{SinkExt, StreamExt};
use rayfarm_protocol::text::{MAX_NAME, escape_cut};
use rayfarm_protocol::{FrameCodec, Hello, MasterToWorker, WorkerToMaster};
use tokio::sync::mpsc;
use tokio_util::codec::Framed;

use crate::server::{BoxStream, Shared};
use crate::state::Reply;
use crate::validate::check_block;

type Conn = Framed<BoxStream, FrameCodec<WorkerToMaster, MasterToWorker>>;

/// How long the reason for closing may take to reach a worker that does not read.
const LAST_WORD_WITHIN: Duration = Duration::from_secs(2);

pub(crate) async fn serve(shared: Arc<Shared>, mut conn: Conn, hello: Hello) -> Result<(), String> {
    let patience = shared.config.register_timeout;
    let report = match tokio::time::timeout(patience, conn.next()).await {
        Ok(Some(Ok(WorkerToMaster::Register(r)))) => r,
        Ok(Some(Ok(other))) => return Err(format!("expected Register, got {}", other.name())),
        Ok(Some(Err(e))) => return Err(e.to_string()),
        Ok(None) => return Err("closed before registering".into()),
        Err(_) => return Err(format!("no Register within {patience:?} of the welcome")),
    };
    let (tx, mut rx) = mpsc::unbounded_channel();
    let id = shared.lock().register(report, tx);
    tracing::info!(worker = %id, name = %escape_cut(&hello.name, MAX_NAME), "worker joined");
    let mut stop = shared.stop.subscribe();
    // Whether assets it asked for may be waiting in its queue.
    let mut assets = false;
    let within = shared.config.send_timeout;
    let result = loop {
        tokio::select! {
            msg = conn.next() => match msg {
                Some(Ok(m)) => {
                    if matches!(m, WorkerToMaster::BlockDone { .. }) {
                        writer_caught_up(&shared).await;
                    }
                    assets |= matches!(m, WorkerToMaster::AssetRequest { .. });
                    let reply = match &m {
                        WorkerToMaster::BlockDone { lease, block, .. } => match check_block(block) {
                            Ok(()) => None,
                            Err(e) => Some(Reply::Close(format!("lease {lease}: {e}"))),
                        },
                        _ => None,
                    };
                    let reply = reply.unwrap_or_else(|| shared.lock().on_worker_message(id, m));
                    shared.write_finished();
                    match reply {
                        Reply::Continue => {}
                        Reply::Goodbye => break Ok(()),
                        Reply::Close(why) => {
                            tracing::warn!(worker = %id, "closing: {why}");
                            let error = MasterToWorker::Error { message: why.clone() };
                            let _ = tokio::time::timeout(LAST_WORD_WITHIN, conn.send(error)).await;
                            break Err(why);
                        }
                    }
                }
                Some(Err(e)) => break Err(e.to_string()),
                None => break Err("connection closed".into()),
            },
            out = rx.recv() => match out {
                Some(m) => {
                    if let Err(e) = send_within(&mut conn, m, within).await {
                        break Err(e);
                    }
                }
                None => break Ok(()),
            },
            // One asset at a time, and only once the socket took the one before.
            () = std::future::ready(()), if assets => {
                let next = shared.lock().next_asset(id);
                match next {
                    Some(m) => {
                        if let Err(e) = send_within(&mut conn, m, within).await {
                            break Err(e);
                        }
                    }
                    None => assets = false,
                }
            }
            _ = stop.changed() => break Ok(()),
        }
    };
    shared.lock().worker_lost(id);
    tracing::info!(worker = %id, "worker left");
    result
}

/// Sends `m`, or gives up after `within` (a peer that reads nothing).
async fn send_within(conn: &mut Conn, m: MasterToWorker, within: Duration) -> Result<(), String> {
    match tokio::time::timeout(within, conn.send(m)).await {
        Ok(r) => r.map_err(|e| e.to_string()),
        Err(_) => Err(format!("took nothing for {within:?}")),
    }
}

/// Sums the data dir's writer may have queued before a worker's next block is taken:
/// past it, the connection reads no more until the disk catches up (the worker holds
/// its blocks meanwhile), so a slow disk costs the master a bounded amount of memory.
const WRITER_BACKLOG_BYTES: u64 = 512 << 20;

/// Waits while the writer's backlog is over [`WRITER_BACKLOG_BYTES`].
async fn writer_caught_up(shared: &Shared) {
    let Some(writer) = shared.lock().writer() else {
        return;
    };
    while writer.backlog_bytes() > WRITER_BACKLOG_BYTES && writer.failed().is_none() {
        tokio::time::sleep(std::time::Duration::from_millis(5)).await;
    }
}
