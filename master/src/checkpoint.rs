//! Per-job files in the data dir: `jobs/ID/bundle` (the submission as received: scene
//! and assets) and `jobs/ID/checkpoint` (the job's committed and leased buckets as of a
//! journal position, so the journal can be compacted; its film's sums are in
//! `jobs/ID/tiles`, [`crate::tiles`]).
//!
//! Both are written to a temporary name, synced, renamed into place and the directory
//! synced: a crash leaves the old file or the new one, never half of one. Both carry a
//! CRC-32 of their payload; a file that fails it is refused with an error naming it.
//! This module owns the formats only; when they are written is `crate::durable`'s call.

use std::io::Write;
use std::path::{Path, PathBuf};

use rayfarm_core::Bucket;
use rayfarm_protocol::{JobId, LeaseId, Submission};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::journal::sync_dir;

/// First bytes of a checkpoint file; the digit is its format (3: the film is in the
/// tile file, as [`crate::durable`]'s data format 4 and later).
const CKPT_MAGIC: &[u8; 8] = b"RFCKPT3\n";
/// First bytes of a bundle file.
const BUNDLE_MAGIC: &[u8; 8] = b"RFBNDL1\n";

/// A block or lease by its fencing token, with its bucket.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct LeaseRef {
    /// The master incarnation that granted the lease.
    pub epoch: u64,
    /// The lease.
    pub lease: LeaseId,
    /// The bucket it covered (the block's bucket, for a committed one).
    pub bucket: Bucket,
}

/// Which of a job's buckets are committed and leased as of a journal position (its
/// film, as of then, is in its tile file).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    /// The job.
    pub job: JobId,
    /// Covers every journal record of the job with a sequence number up to this one.
    pub seq: u64,
    /// The committed blocks.
    pub committed: Vec<LeaseRef>,
    /// Leases granted and not committed as of `seq` (in flight, if the master died then).
    pub leased: Vec<LeaseRef>,
}

/// What went wrong with a per-job file.
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    /// Reading or writing failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not one of ours, or its CRC or payload is bad.
    #[error("{path}: {why}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        why: String,
    },
}

/// `DATA_DIR/jobs/ID`.
pub fn job_dir(data_dir: &Path, job: JobId) -> PathBuf {
    data_dir.join("jobs").join(job.to_string())
}

/// Where a job's checkpoint lives.
pub fn checkpoint_path(data_dir: &Path, job: JobId) -> PathBuf {
    job_dir(data_dir, job).join("checkpoint")
}

/// Where a job's bundle lives.
pub fn bundle_path(data_dir: &Path, job: JobId) -> PathBuf {
    job_dir(data_dir, job).join("bundle")
}

/// Writes `magic · CRC · postcard(value)` to `path` atomically.
fn write_atomic<T: Serialize>(path: &Path, magic: &[u8; 8], value: &T) -> Result<(), FileError> {
    let io = |source| FileError::Io {
        path: path.to_owned(),
        source,
    };
    let dir = path.parent().expect("per-job files live in a directory");
    rayfarm_protocol::private::create_dir_all(dir).map_err(io)?;
    let payload = postcard::to_stdvec(value).map_err(|e| FileError::Corrupt {
        path: path.to_owned(),
        why: format!("encoding: {e}"),
    })?;
    let tmp = path.with_extension("tmp");
    let mut f = rayfarm_protocol::private::create(&tmp).map_err(io)?;
    f.write_all(magic).map_err(io)?;
    f.write_all(&crc32fast::hash(&payload).to_le_bytes())
        .map_err(io)?;
    f.write_all(&payload).map_err(io)?;
    f.sync_all().map_err(io)?;
    drop(f);
    std::fs::rename(&tmp, path).map_err(io)?;
    sync_dir(dir).map_err(io)
}

/// Reads what [`write_atomic`] wrote; `Ok(None)` when the file does not exist.
fn read_checked<T: DeserializeOwned>(path: &Path, magic: &[u8; 8]) -> Result<Option<T>, FileError> {
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(source) => {
            return Err(FileError::Io {
                path: path.to_owned(),
                source,
            });
        }
    };
    let corrupt = |why: String| FileError::Corrupt {
        path: path.to_owned(),
        why,
    };
    if bytes.len() < 12 || &bytes[..8] != magic {
        return Err(corrupt("not a rayfarm file of this kind".into()));
    }
    let crc = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
    let payload = &bytes[12..];
    if crc32fast::hash(payload) != crc {
        return Err(corrupt("CRC mismatch".into()));
    }
    postcard::from_bytes(payload)
        .map(Some)
        .map_err(|e| corrupt(format!("payload: {e}")))
}

impl Checkpoint {
    /// Writes the checkpoint over the job's previous one.
    pub fn save(&self, data_dir: &Path) -> Result<(), FileError> {
        write_atomic(&checkpoint_path(data_dir, self.job), CKPT_MAGIC, self)
    }

    /// The job's checkpoint, if it has one.
    pub fn load(data_dir: &Path, job: JobId) -> Result<Option<Self>, FileError> {
        read_checked(&checkpoint_path(data_dir, job), CKPT_MAGIC)
    }
}

/// Writes a job's bundle.
pub fn save_bundle(data_dir: &Path, job: JobId, sub: &Submission) -> Result<(), FileError> {
    write_atomic(&bundle_path(data_dir, job), BUNDLE_MAGIC, sub)
}

/// Reads a job's bundle.
pub fn load_bundle(data_dir: &Path, job: JobId) -> Result<Option<Submission>, FileError> {
    read_checked(&bundle_path(data_dir, job), BUNDLE_MAGIC)
}

/// Removes a job's film from its directory (its checkpoint and tiles), keeping its
/// bundle: the job starts over.
pub fn remove_film(data_dir: &Path, job: JobId) {
    for path in [
        checkpoint_path(data_dir, job),
        crate::tiles::tiles_path(data_dir, job),
    ] {
        if let Err(e) = std::fs::remove_file(&path)
            && e.kind() != std::io::ErrorKind::NotFound
        {
            tracing::warn!(path = %path.display(), "cannot remove a reset job's film: {e}");
        }
    }
}

/// Removes a job's directory (bundle, checkpoint, tiles) once the job has ended.
pub fn remove_job(data_dir: &Path, job: JobId) {
    let dir = job_dir(data_dir, job);
    if let Err(e) = std::fs::remove_dir_all(&dir)
        && e.kind() != std::io::ErrorKind::NotFound
    {
        tracing::warn!(dir = %dir.display(), "cannot remove an ended job's files: {e}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayfarm_core::{Rect, SampleRange};

    fn checkpoint() -> Checkpoint {
        let bucket = Bucket {
            rect: Rect::full(4, 2),
            samples: SampleRange::all(3),
        };
        Checkpoint {
            job: JobId(3),
            seq: 42,
            committed: vec![LeaseRef {
                epoch: 2,
                lease: LeaseId(9),
                bucket,
            }],
            leased: vec![],
        }
    }

    #[test]
    fn a_checkpoint_round_trips_and_a_missing_one_is_none() {
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(Checkpoint::load(dir.path(), JobId(3)).unwrap(), None);
        let c = checkpoint();
        c.save(dir.path()).unwrap();
        assert_eq!(Checkpoint::load(dir.path(), JobId(3)).unwrap(), Some(c));
        assert!(
            !checkpoint_path(dir.path(), JobId(3))
                .with_extension("tmp")
                .exists()
        );
    }

    #[test]
    fn a_corrupt_checkpoint_is_refused_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        checkpoint().save(dir.path()).unwrap();
        let path = checkpoint_path(dir.path(), JobId(3));
        let mut bytes = std::fs::read(&path).unwrap();
        let last = bytes.len() - 1;
        bytes[last] ^= 1;
        std::fs::write(&path, &bytes).unwrap();
        let err = Checkpoint::load(dir.path(), JobId(3))
            .unwrap_err()
            .to_string();
        assert!(err.contains("checkpoint") && err.contains("CRC"), "{err}");
        std::fs::write(&path, b"hello").unwrap();
        let err = Checkpoint::load(dir.path(), JobId(3))
            .unwrap_err()
            .to_string();
        assert!(err.contains("not a rayfarm file"), "{err}");
    }
}
