//! One worker connection: registration, then messages both ways until either side
//! ends it. The state changes live in [`crate::state`]; this file moves frames, and
//! refuses a block no honest render could make ([`crate::validate::check_block`])
//! before it reaches the state.

use std::sync::Arc;

use futures::{SinkExt, StreamExt};
use rayfarm_protocol::{FrameCodec, Hello, MasterToWorker, WorkerToMaster};
use tokio::sync::mpsc;
use tokio_util::codec::Framed;

use crate::server::{BoxStream, Shared};
use crate::state::Reply;
use crate::validate::check_block;

type Conn = Framed<BoxStream, FrameCodec<WorkerToMaster, MasterToWorker>>;

pub(crate) async fn serve(shared: Arc<Shared>, mut conn: Conn, hello: Hello) -> Result<(), String> {
    let report = match conn.next().await {
        Some(Ok(WorkerToMaster::Register(r))) => r,
        Some(Ok(other)) => return Err(format!("expected Register, got {other:?}")),
        Some(Err(e)) => return Err(e.to_string()),
        None => return Err("closed before registering".into()),
    };
    let (tx, mut rx) = mpsc::unbounded_channel();
    let id = shared.lock().register(report, tx);
    tracing::info!(worker = %id, name = %hello.name, "worker joined");
    let mut stop = shared.stop.subscribe();
    let result = loop {
        tokio::select! {
            msg = conn.next() => match msg {
                Some(Ok(m)) => {
                    if matches!(m, WorkerToMaster::BlockDone { .. }) {
                        writer_caught_up(&shared).await;
                    }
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
                            let _ = conn.send(MasterToWorker::Error { message: why.clone() }).await;
                            break Err(why);
                        }
                    }
                }
                Some(Err(e)) => break Err(e.to_string()),
                None => break Err("connection closed".into()),
            },
            out = rx.recv() => match out {
                Some(m) => {
                    if let Err(e) = conn.send(m).await {
                        break Err(e.to_string());
                    }
                }
                None => break Ok(()),
            },
            _ = stop.changed() => break Ok(()),
        }
    };
    shared.lock().worker_lost(id);
    tracing::info!(worker = %id, "worker left");
    result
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
