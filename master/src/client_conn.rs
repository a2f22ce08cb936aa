//! One client connection: each request gets exactly one reply. A client that asks
//! nothing for `client_idle_timeout` is closed (the time a request takes to answer is
//! not idle).

use std::sync::Arc;

use futures::{SinkExt, StreamExt};
use rayfarm_protocol::{
    ClientToMaster, FETCH_PART_BYTES, FrameCodec, ImageKind, JobState, MasterToClient,
};
use tokio_util::codec::Framed;

use crate::output;
use crate::server::{BoxStream, Shared};
use crate::validate::validate;

type Conn = Framed<BoxStream, FrameCodec<ClientToMaster, MasterToClient>>;

pub(crate) async fn serve(shared: Arc<Shared>, mut conn: Conn) -> Result<(), String> {
    let mut stop = shared.stop.subscribe();
    let idle = shared.config.client_idle_timeout;
    loop {
        let req = tokio::select! {
            r = tokio::time::timeout(idle, conn.next()) => match r {
                Ok(Some(Ok(r))) => r,
                Ok(Some(Err(e))) => return Err(e.to_string()),
                Ok(None) => return Ok(()),
                Err(_) => return Err(format!("no request for {idle:?}")),
            },
            _ = stop.changed() => return Ok(()),
        };
        let reply = answer(&shared, req).await;
        let within = shared.config.send_timeout;
        match tokio::time::timeout(within, conn.send(reply)).await {
            Ok(sent) => sent.map_err(|e| e.to_string())?,
            Err(_) => return Err(format!("took no reply for {within:?}")),
        }
    }
}

async fn answer(shared: &Arc<Shared>, req: ClientToMaster) -> MasterToClient {
    match req {
        ClientToMaster::Submit(sub) => {
            // What does not fit is refused before the work (and memory) of checking it.
            let d = &sub.description;
            let asset_bytes = sub.assets.iter().map(|(_, b)| b.len() as u64).sum();
            let refusal = shared
                .lock()
                .memory_refusal(d.film.width, d.film.height, asset_bytes);
            if let Some(message) = refusal {
                return MasterToClient::Error { message };
            }
            // Hashing every asset and decoding every mesh and image takes seconds for a
            // large scene: off the runtime's threads, so that no connection waits on it.
            let limits = shared.config.limits.clone();
            let checked = tokio::task::spawn_blocking(move || {
                let result = validate(&sub, &limits);
                (sub, result)
            })
            .await;
            match checked {
                Ok((sub, result)) => submit_checked(shared, sub, result).await,
                Err(e) => MasterToClient::Error {
                    message: format!("validation failed: {e}"),
                },
            }
        }
        ClientToMaster::Status => MasterToClient::Status(shared.lock().status()),
        ClientToMaster::Cancel { job } => match shared.lock().cancel(job) {
            Some(state) => MasterToClient::Cancelled { job, state },
            None => MasterToClient::Error {
                message: format!("no job {job}"),
            },
        },
        ClientToMaster::Report { job } => {
            let master = crate::Master {
                shared: shared.clone(),
            };
            match tokio::task::spawn_blocking(move || master.report(job)).await {
                Ok(Some(r)) => MasterToClient::Report(Box::new(r)),
                Ok(None) => MasterToClient::Error {
                    message: format!("no job {job}"),
                },
                Err(e) => MasterToClient::Error {
                    message: format!("job {job}: its report failed: {e}"),
                },
            }
        }
        ClientToMaster::Fetch { job, file, offset } => {
            let state = shared
                .lock()
                .jobs
                .get(&job)
                .map(|j| (j.state, j.writing, j.error.clone()));
            match state {
                None => MasterToClient::Error {
                    message: format!("no job {job}"),
                },
                Some((JobState::Done, false, _)) => {
                    let (exr, png) = output::paths(&shared.config.data_dir, job);
                    let path = match file {
                        ImageKind::Exr => exr,
                        ImageKind::Png => png,
                    };
                    match read_part(&path, offset).await {
                        Ok((total, bytes)) => MasterToClient::ImagePart {
                            job,
                            file,
                            total,
                            offset,
                            bytes,
                        },
                        Err(e) => MasterToClient::Error {
                            message: format!("job {job}: reading {}: {e}", path.display()),
                        },
                    }
                }
                Some((state, _, error)) => MasterToClient::Error {
                    message: match error {
                        Some(e) => format!("job {job} is {state:?}: {e}"),
                        None => format!("job {job} is not done (it is {})", word(state)),
                    },
                },
            }
        }
    }
}

/// The file's size and up to [`FETCH_PART_BYTES`] of it from `offset` (none past its end).
async fn read_part(path: &std::path::Path, offset: u64) -> std::io::Result<(u64, Vec<u8>)> {
    use tokio::io::{AsyncReadExt, AsyncSeekExt};
    let mut f = tokio::fs::File::open(path).await?;
    let total = f.metadata().await?.len();
    let n = total.saturating_sub(offset).min(FETCH_PART_BYTES);
    let mut bytes = vec![0; n as usize];
    f.seek(std::io::SeekFrom::Start(offset.min(total))).await?;
    f.read_exact(&mut bytes).await?;
    Ok((total, bytes))
}

fn word(s: JobState) -> &'static str {
    match s {
        JobState::Queued => "queued",
        JobState::Running => "running",
        JobState::Done => "being written",
        JobState::Failed => "failed",
        JobState::Cancelled => "cancelled",
    }
}

/// Queues a submission that passed validation (durably first), or says why it did not.
async fn submit_checked(
    shared: &Arc<Shared>,
    sub: Box<rayfarm_protocol::Submission>,
    checked: Result<rayfarm_core::AssetStore, crate::validate::Invalid>,
) -> MasterToClient {
    match checked {
        Ok(assets) => {
            let queued = shared.lock().submit_durably(*sub, assets);
            let (job, on_disk) = match queued {
                Ok(q) => q,
                Err(message) => {
                    tracing::warn!("submission refused: {message}");
                    return MasterToClient::Error { message };
                }
            };
            // The id is the client's to wait on: answer once the job survives a crash,
            // and never with an id the data dir does not hold.
            let written = on_disk
                .await
                .unwrap_or_else(|_| Err("the data dir's writer stopped".into()));
            match written {
                Ok(()) => {
                    shared.lock().schedule(job);
                    tracing::info!(%job, "job queued");
                    MasterToClient::Submitted { job }
                }
                Err(e) => {
                    shared.lock().withdraw(job);
                    tracing::error!("a job could not be written to the data dir: {e}");
                    MasterToClient::Error {
                        message: format!(
                            "the master could not write the job to its data dir ({e}); it \
                             accepts no job until it is restarted with space to write"
                        ),
                    }
                }
            }
        }
        Err(e) => MasterToClient::Error {
            message: e.to_string(),
        },
    }
}
