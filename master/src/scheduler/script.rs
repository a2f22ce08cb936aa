//! Scenario scripts for the scheduler (toyDB style): one file per scenario under
//! `master/testdata/scheduler/`. A file is blocks of commands, each followed by a
//! `---` line and the output it must produce, then a blank line. `#` starts a comment.
//!
//! Commands: `policy notail` (first: a fresh scheduler with that policy; default fcfs),
//! `job j1 buckets=4 [priority=2] [rows=8] [probe]`, `join w1 [threads=2]`,
//! `request w1 [n]`, `done w1 j1/b0 [secs=2]` or `done w1 lease=3 [bucket=j1/b2]`,
//! `progress w1 lease=3 rows=2` (started) or `progress w1 lease=3 queued`,
//! `shrunk w1 lease=3 rows_end=4`, `return w1 lease=3`, `heartbeat w1`, `lost w1`,
//! `tick 10` (seconds), `cancel j1`, `forget j1`, `status`.
//! Bucket `i` of a scripted job is column `i` (one pixel wide, `rows` tall, default 1)
//! with one sample; with `probe`, buckets `0..n` are columns `0..n` with sample 0 and
//! buckets `n..2n` the same columns with samples 1..4 (a probe pass and the rest).
//! `UPDATE_SCENARIOS=1 cargo test` rewrites the expected output (review the diff!).

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::Path;
use std::time::Duration;

use rayfarm_core::{Bucket, Rect, SampleRange};
use rayfarm_protocol::{JobId, LeaseId, WorkerId};

use super::{BucketState, Fcfs, Output, Scheduler, Verdict, policy_by_name};

const LEASE_TTL: Duration = Duration::from_secs(6);

fn bucket(i: u32) -> Bucket {
    column(i, 1, SampleRange::all(1))
}

fn column(i: u32, rows: u32, samples: SampleRange) -> Bucket {
    Bucket {
        rect: Rect {
            x0: i,
            y0: 0,
            x1: i + 1,
            y1: rows,
        },
        samples,
    }
}

struct Runner {
    sched: Scheduler,
    now: Duration,
}

fn id(word: &str, prefix: char) -> Result<u64, String> {
    word.strip_prefix(prefix)
        .and_then(|n| n.parse().ok())
        .ok_or_else(|| format!("expected {prefix}N, got {word:?}"))
}

/// `j1/b0` → (job, index).
fn job_bucket(word: &str) -> Result<(JobId, u32), String> {
    let (j, b) = word
        .split_once('/')
        .ok_or_else(|| format!("expected jN/bM, got {word:?}"))?;
    Ok((JobId(id(j, 'j')?), id(b, 'b')? as u32))
}

fn name_bucket(job: JobId, index: u32) -> String {
    format!("j{job}/b{index}")
}

impl Runner {
    fn new() -> Self {
        Self {
            sched: Scheduler::new(LEASE_TTL, Box::new(Fcfs)),
            now: Duration::ZERO,
        }
    }

    fn run(&mut self, line: &str, out: &mut String) -> Result<(), String> {
        let mut words = line.split_whitespace();
        let cmd = words.next().unwrap_or_default();
        let args: Vec<&str> = words.collect();
        let kv: HashMap<&str, &str> = args.iter().filter_map(|a| a.split_once('=')).collect();
        let num = |k: &str, default: u64| -> Result<u64, String> {
            kv.get(k)
                .map_or(Ok(default), |v| v.parse().map_err(|e| format!("{k}: {e}")))
        };
        let worker = || -> Result<WorkerId, String> {
            Ok(WorkerId(id(args.first().ok_or("missing worker")?, 'w')?))
        };
        let now = self.now;
        match cmd {
            "policy" => {
                let name = args.first().ok_or("missing policy name")?;
                let policy = policy_by_name(name).ok_or_else(|| format!("no policy {name}"))?;
                self.sched = Scheduler::new(LEASE_TTL, policy);
            }
            "job" => {
                let job = JobId(id(args.first().ok_or("missing job")?, 'j')?);
                let n = num("buckets", 1)? as u32;
                let prio = num("priority", 0)? as i32;
                let rows = num("rows", 1)? as u32;
                let buckets: Vec<Bucket> = if args.contains(&"probe") {
                    let probe = SampleRange { start: 0, end: 1 };
                    let rest = SampleRange { start: 1, end: 4 };
                    (0..n)
                        .map(|i| column(i, rows, probe))
                        .chain((0..n).map(|i| column(i, rows, rest)))
                        .collect()
                } else {
                    (0..n)
                        .map(|i| column(i, rows, SampleRange::all(1)))
                        .collect()
                };
                self.sched.add_job(job, prio, buckets, now);
            }
            "extend" => {
                // The next pass of a job: one more sample for columns 0..buckets.
                let job = JobId(id(args.first().ok_or("missing job")?, 'j')?);
                let n = num("buckets", 1)? as u32;
                let pass = num("pass", 1)? as u32;
                let rows = num("rows", 1)? as u32;
                let samples = SampleRange {
                    start: pass,
                    end: pass + 1,
                };
                let buckets = (0..n).map(|i| column(i, rows, samples)).collect();
                if self.sched.extend_job(job, buckets, now).is_none() {
                    out.push_str(&format!("no job {job}\n"));
                }
            }
            "progress" => {
                let w = worker()?;
                let lease = LeaseId(num("lease", 0)?);
                let started = !args.contains(&"queued");
                let rows = num("rows", 0)? as u32;
                self.sched.on_progress(w, lease, started, rows, now);
            }
            "shrunk" => {
                let w = worker()?;
                let lease = LeaseId(num("lease", 0)?);
                let rows_end = num("rows_end", 0)? as u32;
                self.sched.on_shrunk(w, lease, rows_end, now);
            }
            "join" => self
                .sched
                .on_worker_joined(worker()?, num("threads", 1)? as u32),
            "request" => {
                let n = args
                    .get(1)
                    .map_or(Ok(1), |v| v.parse().map_err(|e| format!("{e}")))?;
                self.sched.on_bucket_requested(worker()?, n, now);
            }
            "heartbeat" => self.sched.on_heartbeat(worker()?, now),
            "lost" => self.sched.on_worker_lost(worker()?, now),
            "tick" => {
                let s: u64 = args
                    .first()
                    .ok_or("missing seconds")?
                    .parse()
                    .map_err(|e| format!("{e}"))?;
                self.now += Duration::from_secs(s);
                self.sched.tick(self.now);
            }
            "done" | "return" => {
                let w = worker()?;
                let lease = self.find_lease(w, &args[1..], &kv)?;
                if cmd == "return" {
                    self.sched.on_lease_returned(w, lease, now);
                } else {
                    let b = match kv.get("bucket") {
                        Some(jb) => bucket(job_bucket(jb)?.1),
                        // A lease never issued: any bucket will do.
                        None => match self.sched.core.leases.get(&lease) {
                            Some(r) => r.bucket,
                            None => bucket(0),
                        },
                    };
                    let secs = kv.get("secs").map_or(Ok(1.0), |v| {
                        v.parse::<f64>().map_err(|e| format!("secs: {e}"))
                    })?;
                    let v = self.sched.on_block_done(w, lease, &b, secs, now);
                    let _ = match v {
                        Verdict::Merge { job, index } => {
                            writeln!(out, "merge {}", name_bucket(job, index))
                        }
                        Verdict::Duplicate { job, index } => {
                            writeln!(out, "duplicate {}", name_bucket(job, index))
                        }
                        Verdict::Unknown => writeln!(out, "unknown lease={lease}"),
                        Verdict::Mismatch { expected } => {
                            writeln!(out, "mismatch expected=b{}", expected.rect.x0)
                        }
                    };
                }
            }
            "cancel" => {
                let job = JobId(id(args.first().ok_or("missing job")?, 'j')?);
                let holders: Vec<String> = self
                    .sched
                    .cancel_job(job)
                    .iter()
                    .map(|w| format!("w{w}"))
                    .collect();
                let _ = writeln!(out, "cancelled j{job} holders=[{}]", holders.join(","));
            }
            "forget" => self
                .sched
                .forget_job(JobId(id(args.first().ok_or("missing job")?, 'j')?)),
            "status" => self.status(out),
            _ => return Err(format!("unknown command {cmd:?}")),
        }
        while let Some(o) = self.sched.poll() {
            let _ = match o {
                Output::Assign(a) => {
                    let b = a.bucket;
                    let mut extra = String::new();
                    if b.rect.height() > 1 {
                        let _ = write!(extra, " rows={}..{}", b.rect.y0, b.rect.y1);
                    }
                    if b.samples != SampleRange::all(1) {
                        let _ = write!(extra, " samples={}..{}", b.samples.start, b.samples.end);
                    }
                    writeln!(
                        out,
                        "assign w{} {} lease={}{extra}",
                        a.worker,
                        name_bucket(a.job, a.index),
                        a.lease
                    )
                }
                Output::Expired {
                    worker,
                    lease,
                    job,
                    index,
                } => writeln!(
                    out,
                    "expire w{worker} {} lease={lease}",
                    name_bucket(job, index)
                ),
                Output::Shrink {
                    worker,
                    lease,
                    rows_end,
                } => writeln!(out, "shrink w{worker} lease={lease} rows_end={rows_end}"),
                Output::Cancel { worker, lease } => writeln!(out, "cancel w{worker} lease={lease}"),
                Output::JobComplete(job) => writeln!(out, "complete j{job}"),
            };
        }
        Ok(())
    }

    /// `lease=N`, or the latest lease `w` ever held on `jJ/bI`.
    fn find_lease(
        &self,
        w: WorkerId,
        args: &[&str],
        kv: &HashMap<&str, &str>,
    ) -> Result<LeaseId, String> {
        if let Some(l) = kv.get("lease") {
            return Ok(LeaseId(l.parse().map_err(|e| format!("lease: {e}"))?));
        }
        let (job, index) = job_bucket(args.first().ok_or("missing jN/bM or lease=N")?)?;
        self.sched
            .core
            .leases
            .iter()
            .rev()
            .find(|(_, r)| r.worker == w && r.job == job && r.index == index)
            .map(|(id, _)| id)
            .ok_or_else(|| format!("w{w} never held {}", name_bucket(job, index)))
    }

    fn status(&self, out: &mut String) {
        for (id, jb) in &self.sched.core.jobs {
            let list = |s: BucketState| -> String {
                (0..jb.buckets.len() as u32)
                    .filter(|&i| jb.state(i) == s)
                    .map(|i| format!("b{i}"))
                    .collect::<Vec<_>>()
                    .join(",")
            };
            let c = jb.counters();
            let _ = writeln!(
                out,
                "j{id} pending=[{}] leased=[{}] done=[{}] merged={} duplicates={} reassigned={} leases={} splits={} copies={} cancelled={}{}",
                list(BucketState::Pending),
                list(BucketState::Leased),
                list(BucketState::Done),
                c.merged,
                c.duplicates,
                c.reassigned,
                c.leases,
                c.splits,
                c.copies,
                c.cancelled,
                if jb.cancelled { " cancelled" } else { "" },
            );
            assert!(jb.merges().iter().all(|&m| m <= 1), "a bucket merged twice");
        }
        for (id, w) in &self.sched.core.workers {
            let leases: Vec<String> = w.leases.iter().map(|l| l.to_string()).collect();
            let _ = writeln!(
                out,
                "w{id} wanted={} leases=[{}]",
                w.wanted,
                leases.join(",")
            );
        }
    }
}

/// Runs one scenario file; returns (expected, actual) transcripts.
fn run_file(path: &Path) -> (String, String) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut runner = Runner::new();
    let mut actual = String::new();
    let mut pending: Vec<String> = Vec::new();
    let mut lines = text.lines();
    while let Some(line) = lines.next() {
        actual.push_str(line);
        actual.push('\n');
        if line.trim() != "---" {
            let cmd = line.split('#').next().unwrap().trim();
            if !cmd.is_empty() {
                pending.push(cmd.to_string());
            }
            continue;
        }
        for cmd in pending.drain(..) {
            if let Err(e) = runner.run(&cmd, &mut actual) {
                panic!("{}: {cmd:?}: {e}", path.display());
            }
        }
        // The recorded expectation runs to the next blank line (or the end).
        let mut more = false;
        for l in lines.by_ref() {
            if l.trim().is_empty() {
                more = true;
                break;
            }
        }
        if more {
            actual.push('\n');
        }
    }
    assert!(
        pending.is_empty(),
        "{}: commands after the last `---`",
        path.display()
    );
    (text, actual)
}

#[test]
fn scheduler_scenarios() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("testdata/scheduler");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "txt"))
        .collect();
    files.sort();
    assert!(files.len() >= 6, "scenarios missing from {}", dir.display());
    let update = std::env::var_os("UPDATE_SCENARIOS").is_some();
    let mut failed = Vec::new();
    for f in &files {
        let (expected, actual) = run_file(f);
        if expected != actual {
            if update {
                std::fs::write(f, &actual).unwrap();
            } else {
                eprintln!(
                    "--- {} expected:\n{expected}\n--- actual:\n{actual}",
                    f.display()
                );
                failed.push(f.file_name().unwrap().to_string_lossy().into_owned());
            }
        }
    }
    assert!(failed.is_empty(), "scenarios differ: {failed:?}");
}
