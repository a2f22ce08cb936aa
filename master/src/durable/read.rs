//! Reading a data dir back: its format, epoch, checkpoints and journal into what a
//! restart resumes ([`Recovered`]), and the bucket arithmetic of what is left to render.
//! It writes only the format file and the next epoch; the writer thread is [`super`]'s.

use super::*;

/// Adds a job-level record to those compaction keeps. Of a job's passes (adaptive or
/// photon) only the latest is kept, and none once the job is reset or has ended: the
/// latest is all recovery reads, and an adaptive one holds the plan's pixel means.
pub(super) fn keep_job_record(records: &mut Vec<(u64, Record)>, seq: u64, r: Record) {
    let pass = |r: &Record| matches!(r, Record::PassPlanned { .. } | Record::PhotonPass { .. });
    if pass(&r) || matches!(r, Record::JobReset { .. } | Record::JobEnded { .. }) {
        let job = r.job();
        records.retain(|(_, k)| !(pass(k) && k.job() == job));
    }
    records.push((seq, r));
}

/// One job as recovered from the data dir.
#[derive(Debug)]
pub(crate) struct RecoveredJob {
    pub(crate) meta: JobMeta,
    /// How it ended, if it did before the crash.
    pub(crate) ended: Option<(JobState, Option<String>)>,
    /// The submission (`None` for an ended job, whose bundle is gone).
    pub(crate) bundle: Option<Submission>,
    /// Its committed and leased buckets.
    pub(crate) shadow: Shadow,
    /// What is on disk of its film.
    pub(crate) film: RecoveredFilm,
    /// An adaptive job's plan, from its latest [`Record::PassPlanned`] (`None` for a
    /// uniform job, or an adaptive one that must start over).
    pub(crate) plan: Option<Box<Plan>>,
    /// A photon job's latest pass ([`Record::PhotonPass`]).
    pub(crate) photon_pass: Option<u32>,
    /// Leases of the crashed incarnation: where the remaining work is cut (a photon
    /// job's gather buckets are cut by them once its pass is shot again).
    pub(crate) cuts: Vec<Bucket>,
    /// Buckets still to render, in the job's original order (of an adaptive job, its
    /// latest pass's).
    pub(crate) remaining: Vec<Bucket>,
    /// Of `remaining`, those a lease of the crashed incarnation held.
    pub(crate) in_flight: Vec<Bucket>,
    /// Set when the job cannot be resumed (its bundle is missing or corrupt).
    pub(crate) error: Option<String>,
}

/// What recovery found of a live job's film: its tile file, if it wrote one, and the
/// blocks committed after its checkpoint, in journal order, each with its record's seq
/// (a tile's copy holds those up to its own seq; the rest are merged on top of it).
#[derive(Debug, Default)]
pub(crate) struct RecoveredFilm {
    pub(crate) tiles: Option<TileFile>,
    pub(crate) blocks: Vec<(u64, PixelBlock)>,
}

/// Everything [`recover`] read.
pub(crate) struct Recovered {
    /// This incarnation's epoch.
    pub(crate) epoch: u64,
    /// The newest journal position any checkpoint covers.
    pub(crate) max_covered: u64,
    pub(crate) jobs: Vec<RecoveredJob>,
    pub(crate) journal: Journal,
    pub(crate) job_records: Vec<(u64, Record)>,
}

/// Shape of what `DATA_DIR` holds (journal records, checkpoints), kept in
/// `DATA_DIR/format`. Bumped whenever either changes: a record of another shape would
/// otherwise read as a torn journal and be cut. 2: a pixel's sums count its rays.
/// 3: jobs' passes ([`Record::PassPlanned`], [`Record::PhotonPass`]) and their
/// submission time (`JobMeta::submitted_ms`, which a format-2 record lacks: postcard
/// would not decode it, and the journal would be cut there). 4: films in tile files
/// (`jobs/ID/tiles`), checkpoints without them (`jobs/ID/checkpoint`). 5: scene
/// descriptions with textured roughness, layered, mix and diffuse-transmission materials,
/// procedural textures and mappings, and the film's sensor. 6: shapes' alpha cutouts
/// (`ShapeDesc::alpha`), bump- or normal-mapped materials (`MaterialDesc::Bumped`), image
/// textures' `trilinear` and `ewa` filters, lights' and materials' spectra, and the
/// integrator's colour mode (`ColourMode`). 7: environment-map lights
/// (`LightDesc::Environment`), cropped films (`FilmDesc::crop`), participating media
/// (`SceneDescription::media`, `camera_medium`, `ShapeDesc::medium_interface`), the
/// `volpath` integrator, and `measured` materials (`MaterialDesc::Measured`) with their
/// table assets. 8: orthographic, spherical and realistic cameras (`CameraDesc::projection`), the
/// samplers pbrt-v4 has (`SamplerKind`, `Randomization`), goniometric and projection lights,
/// area lights' `power` and images, the integrator's `lightsampler`, grid media (`rgbgrid`,
/// `cloud`, `nanovdb` with its asset kind), quadrics, bilinear patches and Loop subdivision
/// surfaces (`ShapeKind::Quadric`, `Bilinear`, `LoopSubdiv`, `AssetKind::Patches`).
pub(crate) const DATA_FORMAT: u32 = 8;

/// Checks `DATA_DIR/format` against [`DATA_FORMAT`], writing it in a data dir that holds
/// no journal yet. A data dir of another format (or of format 1, which had no such file)
/// is refused by name, before anything in it is read or cut.
pub(super) fn check_format(data_dir: &Path) -> Result<(), String> {
    let path = data_dir.join("format");
    let refuse = |file: &Path, found: &str| {
        format!(
            "{}: written in {found}; this master reads format {DATA_FORMAT}. Finish its \
             jobs with the rayfarm that wrote it, or move the directory aside",
            file.display()
        )
    };
    match std::fs::read_to_string(&path) {
        Ok(s) => match s.trim().parse::<u32>() {
            Ok(DATA_FORMAT) => Ok(()),
            Ok(n) => Err(refuse(&path, &format!("format {n}"))),
            Err(e) => Err(format!("{}: {e}", path.display())),
        },
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            let journal = data_dir.join("journal");
            if std::fs::metadata(&journal).is_ok_and(|m| m.len() > 0) {
                return Err(refuse(&journal, "format 1 (no format file beside it)"));
            }
            let tmp = path.with_extension("tmp");
            let write = || -> std::io::Result<()> {
                rayfarm_protocol::private::write(&tmp, format!("{DATA_FORMAT}\n"))?;
                std::fs::File::open(&tmp)?.sync_all()?;
                std::fs::rename(&tmp, &path)?;
                crate::journal::sync_dir(data_dir)
            };
            write().map_err(|e| format!("{}: {e}", path.display()))
        }
        Err(e) => Err(format!("{}: {e}", path.display())),
    }
}

/// Reads and bumps `DATA_DIR/epoch`.
pub(super) fn next_epoch(data_dir: &Path) -> Result<u64, String> {
    let path = data_dir.join("epoch");
    let last = match std::fs::read_to_string(&path) {
        Ok(s) => s
            .trim()
            .parse::<u64>()
            .map_err(|e| format!("{}: {e}", path.display()))?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => 0,
        Err(e) => return Err(format!("{}: {e}", path.display())),
    };
    let epoch = last + 1;
    let tmp = path.with_extension("tmp");
    let write = || -> std::io::Result<()> {
        let mut f = rayfarm_protocol::private::create(&tmp)?;
        std::io::Write::write_all(&mut f, format!("{epoch}\n").as_bytes())?;
        f.sync_all()?;
        std::fs::rename(&tmp, &path)?;
        crate::journal::sync_dir(data_dir)
    };
    write().map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(epoch)
}

/// A job's checkpoint and tile file: its committed and leased buckets, its film's
/// tiles, and the journal position the checkpoint covers. A damaged checkpoint discards
/// the tiles too (they may hold blocks only it lists), and damaged tiles the checkpoint
/// (it lists blocks only they hold): the job's blocks not in the journal are then
/// rendered again.
pub(super) fn recover_checkpoint(data_dir: &Path, job: JobId) -> (Shadow, RecoveredFilm, u64) {
    let nothing = |e: &dyn std::fmt::Display| {
        tracing::error!(%job, "{e}; its blocks not in the journal are rendered again");
        (Shadow::default(), RecoveredFilm::default(), 0)
    };
    let c = match Checkpoint::load(data_dir, job) {
        Ok(c) => c,
        Err(e) => return nothing(&e),
    };
    let tiles = match TileFile::open(&crate::tiles::tiles_path(data_dir, job)) {
        Ok(t) => t,
        Err(e) => return nothing(&e),
    };
    let mut shadow = Shadow::default();
    let covered = match c {
        Some(c) => {
            shadow.committed = c.committed;
            shadow.leased = c
                .leased
                .into_iter()
                .map(|l| ((l.epoch, l.lease), l.bucket))
                .collect();
            c.seq
        }
        None => 0,
    };
    let film = RecoveredFilm {
        tiles,
        blocks: Vec::new(),
    };
    (shadow, film, covered)
}

/// Reads the data dir: bumps the epoch, opens the journal (cutting a torn tail),
/// rebuilds every job's film and remaining buckets.
pub(crate) fn recover(data_dir: &Path) -> Result<Recovered, String> {
    rayfarm_protocol::private::create_dir_all(data_dir)
        .map_err(|e| format!("{}: {e}", data_dir.display()))?;
    check_format(data_dir)?;
    let epoch = next_epoch(data_dir)?;
    let (journal, replay) = Journal::open(data_dir.join("journal")).map_err(|e| e.to_string())?;
    if let Some(t) = &replay.torn {
        tracing::warn!(path = %journal.path().display(), offset = t.offset,
            discarded = t.discarded, "journal ended in a bad record ({}); cut there", t.why);
    }
    struct Building {
        meta: JobMeta,
        ended: Option<(JobState, Option<String>)>,
        shadow: Shadow,
        film: RecoveredFilm,
        /// Journal records up to this one are in the checkpoint.
        covered: u64,
        /// An adaptive job's latest planned pass.
        pass: Option<(Box<Plan>, Vec<Bucket>)>,
        /// A photon job's latest pass.
        photon_pass: Option<u32>,
    }
    let mut jobs: BTreeMap<JobId, Building> = BTreeMap::new();
    let mut job_records = Vec::new();
    let mut max_covered = 0;
    for (seq, rec) in replay.records {
        let job = rec.job();
        match rec {
            Record::JobSubmitted(meta) => {
                let (shadow, film, covered) = recover_checkpoint(data_dir, job);
                max_covered = max_covered.max(covered);
                job_records.push((seq, Record::JobSubmitted(meta.clone())));
                jobs.insert(
                    job,
                    Building {
                        meta: *meta,
                        ended: None,
                        shadow,
                        film,
                        covered,
                        pass: None,
                        photon_pass: None,
                    },
                );
            }
            Record::JobReset { .. } => {
                if let Some(b) = jobs.get_mut(&job) {
                    if seq > b.covered {
                        b.shadow = Shadow::default();
                        b.film = RecoveredFilm::default();
                    }
                    (b.pass, b.photon_pass) = (None, None);
                }
                keep_job_record(&mut job_records, seq, rec);
            }
            Record::JobEnded {
                state, ref error, ..
            } => {
                if let Some(b) = jobs.get_mut(&job) {
                    b.ended = Some((state, error.clone()));
                    (b.pass, b.photon_pass) = (None, None);
                }
                keep_job_record(&mut job_records, seq, rec);
            }
            Record::PassPlanned {
                ref plan,
                ref buckets,
                ..
            } => {
                if let Some(b) = jobs.get_mut(&job) {
                    b.pass = Some((plan.clone(), buckets.clone()));
                }
                keep_job_record(&mut job_records, seq, rec);
            }
            Record::PhotonPass { pass, .. } => {
                if let Some(b) = jobs.get_mut(&job) {
                    b.photon_pass = Some(pass);
                }
                keep_job_record(&mut job_records, seq, rec);
            }
            Record::LeaseGranted { .. } | Record::BlockCommitted { .. } => {
                if let Some(b) = jobs.get_mut(&job)
                    && b.ended.is_none()
                    && seq > b.covered
                {
                    b.shadow.apply(&rec);
                    if let Record::BlockCommitted { block, .. } = rec {
                        b.film.blocks.push((seq, block));
                    }
                }
            }
        }
    }
    // Job dirs the journal does not know (a crash between a bundle and its record) or
    // whose job ended (a crash before their removal) hold nothing anyone will read.
    if let Ok(dirs) = std::fs::read_dir(data_dir.join("jobs")) {
        for d in dirs.filter_map(Result::ok) {
            let id = d
                .file_name()
                .to_str()
                .and_then(|n| n.parse().ok())
                .map(JobId);
            if id.is_none_or(|id| jobs.get(&id).is_none_or(|b| b.ended.is_some())) {
                let _ = std::fs::remove_dir_all(d.path());
            }
        }
    }
    let mut out = Vec::new();
    for (job, b) in jobs {
        let (plan, pass) = b.pass.unzip();
        let mut rj = RecoveredJob {
            plan,
            film: b.film,
            photon_pass: b.photon_pass,
            cuts: Vec::new(),
            remaining: Vec::new(),
            in_flight: Vec::new(),
            bundle: None,
            error: None,
            ended: b.ended,
            shadow: b.shadow,
            meta: b.meta,
        };
        if rj.ended.is_none() {
            match checkpoint::load_bundle(data_dir, job) {
                Ok(Some(sub)) => rj.bundle = Some(sub),
                Ok(None) => rj.error = Some("its bundle is missing from the data dir".into()),
                Err(e) => rj.error = Some(e.to_string()),
            }
            // Leases of the incarnation that crashed; older ones were counted then.
            let cuts: Vec<Bucket> = rj
                .shadow
                .leased
                .iter()
                .filter(|((e, _), _)| *e + 1 == epoch)
                .map(|(_, b)| *b)
                .collect();
            let done = rj.shadow.committed_buckets();
            // An adaptive job's earlier passes were merged whole before its latest.
            let buckets = pass.as_deref().unwrap_or(&rj.meta.buckets);
            rj.remaining = remaining(buckets, &done, &cuts);
            rj.in_flight = rj
                .remaining
                .iter()
                .filter(|r| cuts.iter().any(|c| inside(r, c)))
                .copied()
                .collect();
            rj.cuts = cuts;
            rj.shadow.leased.clear();
        }
        out.push(rj);
    }
    Ok(Recovered {
        epoch,
        max_covered,
        jobs: out,
        journal,
        job_records,
    })
}

/// Whether `a` lies within `b`: same columns and samples, rows inside.
pub(crate) fn inside(a: &Bucket, b: &Bucket) -> bool {
    a.samples == b.samples
        && a.rect.x0 == b.rect.x0
        && a.rect.x1 == b.rect.x1
        && a.rect.y0 >= b.rect.y0
        && a.rect.y1 <= b.rect.y1
}

/// What is left of `buckets` once `done` is rendered: each bucket's rows not covered by
/// a done block of its columns and samples (splits cut buckets by rows only), as
/// buckets, cut again at the row edges of `cuts` (leases that were in flight) so that
/// the block of such a lease, if it comes, is exactly one of them.
pub(crate) fn remaining(buckets: &[Bucket], done: &[Bucket], cuts: &[Bucket]) -> Vec<Bucket> {
    let mut out = Vec::new();
    for b in buckets {
        let mut covered: Vec<(u32, u32)> = done
            .iter()
            .filter(|d| inside(d, b))
            .map(|d| (d.rect.y0, d.rect.y1))
            .collect();
        covered.sort_unstable();
        let mut edges: Vec<u32> = cuts
            .iter()
            .filter(|c| c.samples == b.samples && c.rect.x0 == b.rect.x0 && c.rect.x1 == b.rect.x1)
            .flat_map(|c| [c.rect.y0, c.rect.y1])
            .filter(|&y| y > b.rect.y0 && y < b.rect.y1)
            .collect();
        edges.sort_unstable();
        let mut y = b.rect.y0;
        let mut gaps = Vec::new();
        for (y0, y1) in covered {
            if y0 > y {
                gaps.push((y, y0));
            }
            y = y.max(y1);
        }
        if y < b.rect.y1 {
            gaps.push((y, b.rect.y1));
        }
        for (g0, g1) in gaps {
            let mut start = g0;
            for &e in edges.iter().filter(|&&e| e > g0 && e < g1) {
                if e > start {
                    out.push(rows(b, start, e));
                    start = e;
                }
            }
            out.push(rows(b, start, g1));
        }
    }
    out
}

pub(super) fn rows(b: &Bucket, y0: u32, y1: u32) -> Bucket {
    Bucket {
        rect: Rect { y0, y1, ..b.rect },
        samples: b.samples,
    }
}
