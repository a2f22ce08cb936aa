//! One client connection: each request gets exactly one reply. A client that asks
//! nothing for `client_idle_timeout` is closed (the time a request takes to answer is
//! not idle).

use std::sync::Arc;

use futures::{SinkExt, StreamExt};
use rayfarm_protocol::{ClientToMaster, FrameCodec, JobState, MasterToClient};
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
        conn.send(reply).await.map_err(|e| e.to_string())?;
    }
}

async fn answer(shared: &Arc<Shared>, req: ClientToMaster) -> MasterToClient {
    match req {
        ClientToMaster::Submit(sub) => {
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
        ClientToMaster::Report { job } => match shared.lock().report(job) {
            Some(r) => MasterToClient::Report(Box::new(r)),
            None => MasterToClient::Error {
                message: format!("no job {job}"),
            },
        },
        ClientToMaster::Fetch { job } => {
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
                    match (tokio::fs::read(&exr).await, tokio::fs::read(&png).await) {
                        (Ok(exr), Ok(png)) => MasterToClient::Image { job, exr, png },
                        (Err(e), _) | (_, Err(e)) => MasterToClient::Error {
                            message: format!("job {job}: reading its image: {e}"),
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
            let (job, on_disk) = shared.lock().submit_durably(*sub, assets);
            // The id is the client's to wait on: answer once the job survives a crash.
            if on_disk.await.is_err() {
                tracing::warn!(%job, "job queued, but not written to the data dir");
            }
            shared.lock().schedule(job);
            tracing::info!(%job, "job queued");
            MasterToClient::Submitted { job }
        }
        Err(e) => MasterToClient::Error {
            message: e.to_string(),
        },
    }
}
