//! Rebuilding the master's state from its data dir at start-up: every job the journal
//! knows, with its film as committed, and the scheduler given only the buckets that
//! were never committed. See [`crate::durable`] for what is on disk.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use rayfarm_core::{AssetStore, Film};
use rayfarm_protocol::{JobId, JobState, Recovery};

use super::{Job, State};
use crate::durable::{self, Durability, RecoveredJob};
use crate::journal::Record;

impl State {
    /// The state kept in `data_dir`: recovers whatever a previous master left there
    /// (cutting a torn journal tail), bumps the incarnation, and resumes every job that
    /// had not ended. Errors name the file that could not be read or written.
    pub fn open(
        heartbeat: Duration,
        policy: &str,
        data_dir: &Path,
        durability: Durability,
    ) -> Result<Self, String> {
        let rec = durable::recover(data_dir)?;
        let mut st = Self::new(heartbeat, policy);
        st.incarnation = rec.epoch;
        let mut shadows = BTreeMap::new();
        let mut resets = Vec::new();
        for rj in rec.jobs {
            let id = rj.meta.job;
            st.last_job = st.last_job.max(id.0);
            if let Some(reset) = st.restore(rj, &mut shadows) {
                resets.push(reset);
            }
        }
        let synced = durable::Synced::default();
        let writer = durable::spawn_writer(
            data_dir.to_owned(),
            rec.journal,
            shadows,
            rec.job_records,
            durability,
            synced.clone(),
        );
        st.synced = Some(synced);
        for r in resets {
            writer.send(durable::Entry::Record(r));
        }
        st.writer = Some(writer);
        let live = st.jobs.values().filter(|j| !j.state.is_final()).count();
        if !st.jobs.is_empty() {
            tracing::info!(
                epoch = st.incarnation,
                jobs = st.jobs.len(),
                live,
                "state recovered"
            );
        }
        st.dispatch();
        Ok(st)
    }

    /// Puts one recovered job back; returns the record that resets it if it must start
    /// over (an adaptive job). Its writer shadow goes into `shadows`.
    fn restore(
        &mut self,
        rj: RecoveredJob,
        shadows: &mut BTreeMap<JobId, durable::Shadow>,
    ) -> Option<Record> {
        let id = rj.meta.job;
        let m = &rj.meta;
        let restarts = (self.incarnation - m.epoch.min(self.incarnation)) as u32;
        let (state, error) = match (&rj.ended, &rj.error, &rj.bundle) {
            (Some((s, e)), _, _) => (*s, e.clone()),
            (None, Some(e), _) => (JobState::Failed, Some(format!("after a restart: {e}"))),
            (None, None, None) => (JobState::Failed, Some("after a restart: no bundle".into())),
            (None, None, Some(_)) => (JobState::Queued, None),
        };
        if state.is_final() {
            if rj.ended.is_none() {
                self.journal(Record::JobEnded {
                    job: id,
                    state,
                    error: error.clone(),
                });
            }
            let spp = m.spp as u64;
            self.jobs.insert(
                id,
                Job {
                    name: m.name.clone(),
                    priority: m.priority,
                    split: m.split,
                    description: Arc::new(m.description.clone()),
                    assets: AssetStore::default(),
                    film: Film::new(m.width, m.height),
                    state,
                    error,
                    buckets: m.buckets.len() as u32,
                    samples_total: m.width as u64 * m.height as u64 * spp,
                    samples_done: 0,
                    submitted: Instant::now(),
                    started: None,
                    finished: Some(Instant::now()),
                    writing: false,
                    asset_bytes_sent: 0,
                    blocks: Vec::new(),
                    adaptive: None,
                    estimated_error: None,
                    recovery: Recovery {
                        restarts,
                        ..Recovery::default()
                    },
                    in_flight: Vec::new(),
                    buckets_recovered: 0,
                },
            );
            return None;
        }
        let sub = rj.bundle.expect("checked above");
        let mut assets = AssetStore::default();
        for (a, bytes) in sub.assets.iter().cloned() {
            // The bundle passed its CRC; a hash mismatch would be a bug of ours.
            if assets.insert_verified(a, bytes).is_err() {
                tracing::error!(job = %id, "bundle asset {} has the wrong hash", a.to_hex());
            }
        }
        let (w, h) = (m.width, m.height);
        if m.adaptive {
            // The plan is not journalled: start over (same image, more work).
            let mut sub = sub;
            sub.assets = Vec::new();
            self.queue(id, sub, assets, None);
            shadows.insert(id, durable::Shadow::empty(w, h));
            let j = self.jobs.get_mut(&id).expect("queued");
            j.recovery.restarts = restarts;
            tracing::warn!(job = %id, "adaptive job restarted from its first pass");
            return Some(Record::JobReset {
                job: id,
                width: w,
                height: h,
            });
        }
        let committed = rj.shadow.committed.len() as u32;
        let samples_recovered: u64 = rj
            .shadow
            .committed
            .iter()
            .map(|c| c.bucket.sample_count())
            .sum();
        let samples_in_flight: u64 = rj.in_flight.iter().map(|b| b.sample_count()).sum();
        let priority = sub.priority;
        let j = Job {
            name: sub.name,
            priority,
            split: m.split,
            description: Arc::new(sub.description),
            assets,
            film: rj.shadow.film.clone(),
            state: JobState::Queued,
            error: None,
            buckets: committed + rj.remaining.len() as u32,
            samples_total: w as u64 * h as u64 * m.spp as u64,
            samples_done: samples_recovered,
            submitted: Instant::now(),
            started: None,
            finished: None,
            writing: false,
            asset_bytes_sent: 0,
            blocks: Vec::new(),
            adaptive: None,
            estimated_error: None,
            recovery: Recovery {
                restarts,
                blocks_recovered: committed,
                samples_recovered,
                in_flight: rj.in_flight.len() as u32,
                samples_in_flight,
                ..Recovery::default()
            },
            in_flight: rj.in_flight,
            buckets_recovered: committed,
        };
        tracing::info!(job = %id, committed, remaining = rj.remaining.len(),
            in_flight = j.recovery.in_flight, "job resumed");
        self.jobs.insert(id, j);
        shadows.insert(id, rj.shadow);
        let now = self.now();
        self.sched.add_job(id, priority, rj.remaining, now);
        None
    }
}
