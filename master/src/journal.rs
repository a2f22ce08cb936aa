//! The master's append-only journal: `DATA_DIR/journal`, one record per durable event.
//!
//! Each record is framed as `length (u32 LE) · CRC-32 of the payload (u32 LE) · payload`,
//! the payload being `postcard((seq, Record))`. Sequence numbers increase by one per
//! record and survive compaction, so a film checkpoint can say which records it covers.
//! A crash at any instant leaves a prefix of whole records followed by at most one torn
//! record; [`Journal::open`] reads the whole records, and cuts the file at the first
//! frame whose length runs past the end, whose CRC does not match or whose payload does
//! not decode (a torn tail, or corruption: nothing after it can be trusted to be framed).
//!
//! This module owns the file format only. What the records mean on recovery is
//! `crate::durable`'s business; it must not know about sockets or the scheduler.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use rayfarm_core::adaptive::Plan;
use rayfarm_core::{Bucket, PixelBlock, SceneDescription};
use rayfarm_protocol::{JobId, JobState, LeaseId, Split};
use serde::{Deserialize, Serialize};

/// Bytes before each payload: length and CRC.
const FRAME_HEADER: usize = 8;

/// Largest payload a record may have (a block of a 16k × 16k bucket fits); a larger
/// length field is corruption.
const MAX_RECORD: usize = 1 << 30;

/// What a job was when it was submitted: enough to list it after its bundle is gone,
/// and its buckets as they were cut (the cut depends on the workers connected then).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JobMeta {
    /// The job.
    pub job: JobId,
    /// Display name.
    pub name: String,
    /// Priority.
    pub priority: i32,
    /// How it was cut (`auto` resolved).
    pub split: Split,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Samples per pixel (an adaptive job's cap).
    pub spp: u32,
    /// The buckets of a uniform job, in scheduler order; empty for an adaptive one.
    pub buckets: Vec<Bucket>,
    /// Whether the job is planned pass by pass (adaptive sampling or photon mapping):
    /// its buckets are then those of its latest pass ([`Record::PassPlanned`],
    /// [`Record::PhotonPass`]).
    pub adaptive: bool,
    /// The master incarnation it was submitted under.
    pub epoch: u64,
    /// When it was submitted, in milliseconds of Unix time: a restarted master counts
    /// its elapsed time from this.
    pub submitted_ms: u64,
    /// The scene without its assets: kept with the record so that an ended job (whose
    /// bundle is gone) is still listed after a restart.
    pub description: SceneDescription,
}

/// One durable event.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Record {
    /// A job was queued; its bundle (`jobs/ID/bundle`) was synced before this record.
    JobSubmitted(Box<JobMeta>),
    /// A lease was granted. Not synced on its own: it only tells recovery which
    /// buckets were in flight (and so are the only ones re-rendered).
    LeaseGranted {
        /// The job.
        job: JobId,
        /// The master incarnation that granted it.
        epoch: u64,
        /// The lease.
        lease: LeaseId,
        /// Its bucket when granted.
        bucket: Bucket,
    },
    /// A block was merged into its job's film. Synced before the worker is acknowledged.
    BlockCommitted {
        /// The job.
        job: JobId,
        /// The incarnation of the lease it came under.
        epoch: u64,
        /// The lease.
        lease: LeaseId,
        /// The sums, exactly as merged.
        block: PixelBlock,
    },
    /// A job's film and committed blocks so far are void (an adaptive or photon job
    /// whose journal kept none of its passes restarted); what follows starts from black.
    JobReset {
        /// The job.
        job: JobId,
        /// Its film's width.
        width: u32,
        /// Its film's height.
        height: u32,
    },
    /// A job ended: done (images written), failed or cancelled.
    JobEnded {
        /// The job.
        job: JobId,
        /// Its final state.
        state: JobState,
        /// Why it failed.
        error: Option<String>,
    },
    /// An adaptive job's pass was planned: the plan as it stands after planning it, and
    /// the pass's buckets. Every earlier pass was merged (and journalled) before it, so
    /// the latest one, the film and the committed blocks are the whole job: recovery
    /// resumes the pass where it stood. Journalled with the blocks that follow it.
    PassPlanned {
        /// The job.
        job: JobId,
        /// The plan (tiles, and their pixels' means at the last boundary: 16 bytes a
        /// pixel of the tiles still open).
        plan: Box<Plan>,
        /// The pass's buckets, as the scheduler was given them.
        buckets: Vec<Bucket>,
    },
    /// A photon job's pass began (its photon buckets were given out). Every earlier
    /// pass was gathered (and journalled) whole before it; recovery shoots this pass
    /// again (its photons are a function of the pass: the same map) and gathers what of
    /// it is not committed.
    PhotonPass {
        /// The job.
        job: JobId,
        /// The pass.
        pass: u32,
    },
}

impl Record {
    /// The job the record is about.
    pub fn job(&self) -> JobId {
        match self {
            Record::JobSubmitted(m) => m.job,
            Record::LeaseGranted { job, .. }
            | Record::BlockCommitted { job, .. }
            | Record::JobReset { job, .. }
            | Record::JobEnded { job, .. }
            | Record::PassPlanned { job, .. }
            | Record::PhotonPass { job, .. } => *job,
        }
    }

    /// Whether a worker or client may be told of it only once it is on disk. A planned
    /// pass is told nobody: the blocks that follow it sync it.
    pub fn must_sync(&self) -> bool {
        !matches!(
            self,
            Record::LeaseGranted { .. } | Record::PassPlanned { .. } | Record::PhotonPass { .. }
        )
    }
}

/// What went wrong with the journal file.
#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    /// Reading, writing or syncing failed.
    #[error("journal {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A record could not be encoded (a bug: every record type encodes).
    #[error("journal {path}: encoding record {seq}: {source}")]
    Encode {
        /// The file.
        path: PathBuf,
        /// The record's sequence number.
        seq: u64,
        /// Why.
        source: postcard::Error,
    },
}

/// Where the readable part of a journal ended early.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Torn {
    /// Offset of the first byte not read as a whole record (the file is cut there).
    pub offset: u64,
    /// Bytes discarded from there to the end.
    pub discarded: u64,
    /// Why the frame at `offset` was refused.
    pub why: &'static str,
}

/// What [`Journal::open`] read.
#[derive(Debug, Default)]
pub struct Replay {
    /// Every whole record, in file order, with its sequence number.
    pub records: Vec<(u64, Record)>,
    /// Set when the file ended in a torn or corrupt frame, which was cut off.
    pub torn: Option<Torn>,
}

/// The open journal, positioned at its end.
#[derive(Debug)]
pub struct Journal {
    path: PathBuf,
    file: File,
    /// File length: where the next record goes.
    len: u64,
    /// Sequence number of the next record.
    next_seq: u64,
}

/// Frames one record.
fn encode(seq: u64, rec: &Record, out: &mut Vec<u8>) -> Result<(), postcard::Error> {
    let payload = postcard::to_stdvec(&(seq, rec))?;
    out.extend_from_slice(&(payload.len() as u32).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
    out.extend_from_slice(&payload);
    Ok(())
}

/// Where and why reading stopped before the end.
type Stop = (usize, &'static str);

/// Reads whole frames from `bytes`; returns them and where and why reading stopped
/// early, if it did.
fn decode_all(bytes: &[u8]) -> (Vec<(u64, Record)>, Option<Stop>) {
    let mut records = Vec::new();
    let mut at = 0;
    while at < bytes.len() {
        let rest = &bytes[at..];
        if rest.len() < FRAME_HEADER {
            return (records, Some((at, "header cut short")));
        }
        let len = u32::from_le_bytes(rest[0..4].try_into().expect("4 bytes")) as usize;
        let crc = u32::from_le_bytes(rest[4..8].try_into().expect("4 bytes"));
        if len > MAX_RECORD {
            return (records, Some((at, "length out of range")));
        }
        if rest.len() < FRAME_HEADER + len {
            return (records, Some((at, "record cut short")));
        }
        let payload = &rest[FRAME_HEADER..FRAME_HEADER + len];
        if crc32fast::hash(payload) != crc {
            return (records, Some((at, "CRC mismatch")));
        }
        match postcard::from_bytes::<(u64, Record)>(payload) {
            Ok(r) => records.push(r),
            Err(_) => return (records, Some((at, "payload does not decode"))),
        }
        at += FRAME_HEADER + len;
    }
    (records, None)
}

/// Syncs a directory, so that a rename or a new file in it survives power loss.
pub(crate) fn sync_dir(dir: &Path) -> std::io::Result<()> {
    File::open(dir)?.sync_all()
}

impl Journal {
    /// Opens (creating) the journal at `path`, reads its records and cuts a torn tail.
    pub fn open(path: impl Into<PathBuf>) -> Result<(Self, Replay), JournalError> {
        let path = path.into();
        let io = |source| JournalError::Io {
            path: path.clone(),
            source,
        };
        let mut file = rayfarm_protocol::private::options()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(io)?;
        let mut bytes = Vec::new();
        file.read_to_end(&mut bytes).map_err(io)?;
        let (records, stop) = decode_all(&bytes);
        let mut torn = None;
        let mut len = bytes.len() as u64;
        if let Some((offset, why)) = stop {
            torn = Some(Torn {
                offset: offset as u64,
                discarded: (bytes.len() - offset) as u64,
                why,
            });
            file.set_len(offset as u64).map_err(io)?;
            file.sync_all().map_err(io)?;
            len = offset as u64;
        }
        file.seek(SeekFrom::Start(len)).map_err(io)?;
        let next_seq = records.last().map_or(1, |(s, _)| s + 1);
        Ok((
            Self {
                path,
                file,
                len,
                next_seq,
            },
            Replay { records, torn },
        ))
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Bytes in the file.
    pub fn len(&self) -> u64 {
        self.len
    }

    /// Whether the file holds no record.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Sequence number the next record will get.
    pub fn next_seq(&self) -> u64 {
        self.next_seq
    }

    /// Numbers the next record at least `next`: after a compaction the journal's last
    /// record may be an old one, and records must never be numbered below what a
    /// checkpoint or a tile copy says it holds (recovery asks for the newest of those).
    pub fn advance_to(&mut self, next: u64) {
        self.next_seq = self.next_seq.max(next);
    }

    /// Appends `records` in one write (not synced: see [`Journal::sync`]); returns the
    /// sequence number of the first.
    pub fn append(&mut self, records: &[Record]) -> Result<u64, JournalError> {
        let first = self.next_seq;
        let mut buf = Vec::new();
        for (i, r) in records.iter().enumerate() {
            let seq = first + i as u64;
            encode(seq, r, &mut buf).map_err(|source| JournalError::Encode {
                path: self.path.clone(),
                seq,
                source,
            })?;
        }
        self.file
            .write_all(&buf)
            .map_err(|source| JournalError::Io {
                path: self.path.clone(),
                source,
            })?;
        self.len += buf.len() as u64;
        self.next_seq += records.len() as u64;
        Ok(first)
    }

    /// Makes every appended record durable.
    pub fn sync(&mut self) -> Result<(), JournalError> {
        self.file.sync_data().map_err(|source| JournalError::Io {
            path: self.path.clone(),
            source,
        })
    }

    /// Replaces the file by `keep` (records with their original sequence numbers, in
    /// order), atomically: written beside it, synced, renamed over it. The next record
    /// keeps counting from where the journal was.
    pub fn rewrite(&mut self, keep: &[(u64, Record)]) -> Result<(), JournalError> {
        let io = |source| JournalError::Io {
            path: self.path.clone(),
            source,
        };
        let tmp = self.path.with_extension("compact");
        let mut buf = Vec::new();
        for (seq, r) in keep {
            encode(*seq, r, &mut buf).map_err(|source| JournalError::Encode {
                path: self.path.clone(),
                seq: *seq,
                source,
            })?;
        }
        let mut f = rayfarm_protocol::private::create(&tmp).map_err(io)?;
        f.write_all(&buf).map_err(io)?;
        f.sync_all().map_err(io)?;
        std::fs::rename(&tmp, &self.path).map_err(io)?;
        if let Some(dir) = self.path.parent() {
            sync_dir(dir).map_err(io)?;
        }
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .open(&self.path)
            .map_err(io)?;
        file.seek(SeekFrom::End(0)).map_err(io)?;
        self.file = file;
        self.len = buf.len() as u64;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayfarm_core::{Rect, SampleRange};

    fn block(y: u32) -> PixelBlock {
        let bucket = Bucket {
            rect: Rect {
                x0: 0,
                y0: y,
                x1: 4,
                y1: y + 1,
            },
            samples: SampleRange::all(2),
        };
        let mut b = PixelBlock::new(bucket);
        for p in &mut b.pixels {
            p.add_sample([0.5, 0.25, 1.0], 1.0);
        }
        b
    }

    fn committed(y: u32) -> Record {
        Record::BlockCommitted {
            job: JobId(1),
            epoch: 1,
            lease: LeaseId(y as u64 + 1),
            block: block(y),
        }
    }

    fn write(path: &Path, records: &[Record]) {
        let (mut j, replay) = Journal::open(path).unwrap();
        assert!(replay.records.is_empty());
        j.append(records).unwrap();
        j.sync().unwrap();
    }

    #[test]
    fn records_come_back_in_order_with_their_sequence_numbers() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("journal");
        let recs: Vec<Record> = (0..5).map(committed).collect();
        write(&path, &recs);
        let (j, replay) = Journal::open(&path).unwrap();
        assert_eq!(replay.torn, None);
        let seqs: Vec<u64> = replay.records.iter().map(|r| r.0).collect();
        assert_eq!(seqs, [1, 2, 3, 4, 5]);
        assert_eq!(
            replay.records.into_iter().map(|r| r.1).collect::<Vec<_>>(),
            recs
        );
        assert_eq!(j.next_seq(), 6);
    }

    #[test]
    fn a_torn_tail_is_cut_at_every_byte_and_appending_goes_on_from_there() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("journal");
        write(&path, &[committed(0), committed(1)]);
        let whole = std::fs::read(&path).unwrap();
        let first_len = {
            let mut v = Vec::new();
            encode(1, &committed(0), &mut v).unwrap();
            v.len()
        };
        // A crash anywhere inside the second record leaves the first one alone.
        for cut in first_len + 1..whole.len() {
            std::fs::write(&path, &whole[..cut]).unwrap();
            let (mut j, replay) = Journal::open(&path).unwrap();
            assert_eq!(replay.records.len(), 1, "cut at {cut}");
            let torn = replay.torn.expect("torn tail reported");
            assert_eq!(torn.offset, first_len as u64);
            assert_eq!(torn.discarded, (cut - first_len) as u64);
            assert_eq!(std::fs::metadata(&path).unwrap().len(), first_len as u64);
            // The next record follows the last whole one, and reads back.
            j.append(&[committed(7)]).unwrap();
            j.sync().unwrap();
            drop(j);
            let (_, again) = Journal::open(&path).unwrap();
            assert_eq!(again.torn, None);
            assert_eq!(again.records.len(), 2);
            assert_eq!(again.records[1], (2, committed(7)));
        }
    }

    #[test]
    fn a_flipped_bit_fails_the_crc_and_drops_that_record_and_all_after_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("journal");
        write(&path, &[committed(0), committed(1), committed(2)]);
        let mut bytes = std::fs::read(&path).unwrap();
        let mut first = Vec::new();
        encode(1, &committed(0), &mut first).unwrap();
        // One bit inside the second record's payload.
        bytes[first.len() + FRAME_HEADER + 3] ^= 0x10;
        std::fs::write(&path, &bytes).unwrap();
        let (_, replay) = Journal::open(&path).unwrap();
        assert_eq!(replay.records, vec![(1, committed(0))]);
        let torn = replay.torn.unwrap();
        assert_eq!(
            (torn.offset, torn.why),
            (first.len() as u64, "CRC mismatch")
        );
    }

    #[test]
    fn a_garbage_length_is_refused_not_allocated() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("journal");
        std::fs::write(&path, [0xff, 0xff, 0xff, 0xff, 0, 0, 0, 0, 1, 2, 3]).unwrap();
        let (j, replay) = Journal::open(&path).unwrap();
        assert!(replay.records.is_empty());
        assert_eq!(replay.torn.unwrap().why, "length out of range");
        assert!(j.is_empty());
    }

    #[test]
    fn rewrite_keeps_sequence_numbers_and_later_appends_continue_them() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("journal");
        write(&path, &[committed(0), committed(1), committed(2)]);
        let (mut j, replay) = Journal::open(&path).unwrap();
        let keep: Vec<_> = replay.records.into_iter().skip(2).collect();
        j.rewrite(&keep).unwrap();
        j.append(&[committed(3)]).unwrap();
        j.sync().unwrap();
        drop(j);
        let (_, replay) = Journal::open(&path).unwrap();
        let seqs: Vec<u64> = replay.records.iter().map(|r| r.0).collect();
        assert_eq!(seqs, [3, 4]);
    }
}
