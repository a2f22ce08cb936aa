//! Good manners on a desktop: when a worker may render.
//!
//! Owns the weekly schedule (its syntax and which minutes it allows), the busy test
//! (other processes' CPU load above a threshold, with hysteresis so that a short burst
//! does not pause and a short lull does not resume), the scene memory estimate, and the
//! decision that combines them. Pure and clock-free: the caller passes the time of week,
//! a monotonic `now` and the measured load ([`crate::activity`] reads them from the
//! machine); what a pause does to leases is the session's business.

use std::collections::HashMap;
use std::fmt;
use std::time::Duration;

use rayfarm_core::description::{AssetKind, LightDesc, ShapeKind};
use rayfarm_core::texture::ImageFile;
use rayfarm_core::{AssetId, AssetStore, MeshData, SceneDescription};

/// Minutes in a week; minute 0 is Monday 00:00, local time.
pub const WEEK_MINUTES: u32 = 7 * 24 * 60;

const DAYS: [&str; 7] = ["mon", "tue", "wed", "thu", "fri", "sat", "sun"];

/// The hours of the week a worker may render.
///
/// Syntax: comma-separated entries `DAYS HOURS`, where `DAYS` is a day (`mon` … `sun`),
/// a range (`mon-fri`, `fri-mon` wraps) or `daily`, and `HOURS` is `HH:MM-HH:MM` (an
/// end at or before the start runs into the next day: `mon 18:00-08:00` is Monday
/// evening to Tuesday morning), or `all`. `always` (the default) allows every minute,
/// `never` none. Example: `mon-fri 18:00-08:00, sat-sun all`.
#[derive(Clone, PartialEq, Eq)]
pub struct Schedule {
    /// Bit `m` set: minute `m` of the week is allowed.
    minutes: Box<[u64]>,
    /// The text it was parsed from, for messages.
    text: String,
}

impl fmt::Debug for Schedule {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Schedule({:?})", self.text)
    }
}

impl Default for Schedule {
    fn default() -> Self {
        Self::parse("always").expect("always parses")
    }
}

/// Why a schedule did not parse.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("schedule entry {entry:?}: {message}")]
pub struct ScheduleError {
    /// The entry at fault.
    pub entry: String,
    /// What is wrong.
    pub message: String,
}

impl Schedule {
    /// Parses the syntax above.
    pub fn parse(text: &str) -> Result<Self, ScheduleError> {
        let words = (WEEK_MINUTES as usize).div_ceil(64);
        let mut s = Self {
            minutes: vec![0; words].into_boxed_slice(),
            text: text.trim().to_string(),
        };
        match text.trim() {
            "always" | "" => {
                s.allow_span(0, WEEK_MINUTES);
                return Ok(s);
            }
            "never" => return Ok(s),
            _ => {}
        }
        for entry in text.split(',') {
            let err = |message: &str| ScheduleError {
                entry: entry.trim().to_string(),
                message: message.to_string(),
            };
            let mut parts = entry.split_whitespace();
            let (Some(days), Some(hours), None) = (parts.next(), parts.next(), parts.next()) else {
                return Err(err("expected DAYS HOURS, e.g. `mon-fri 18:00-08:00`"));
            };
            let days = parse_days(days)
                .ok_or_else(|| err("days are mon…sun, a range such as mon-fri, or daily"))?;
            let (start, len) = if hours == "all" {
                (0, 24 * 60)
            } else {
                let (a, b) = hours
                    .split_once('-')
                    .ok_or_else(|| err("hours are HH:MM-HH:MM or all"))?;
                let a = parse_clock(a).ok_or_else(|| err("a time is HH:MM, 00:00 to 24:00"))?;
                let b = parse_clock(b).ok_or_else(|| err("a time is HH:MM, 00:00 to 24:00"))?;
                // An end at or before the start runs past midnight.
                let len = if b > a { b - a } else { b + 24 * 60 - a };
                (a, len)
            };
            for d in days {
                s.allow_span(d * 24 * 60 + start, len);
            }
        }
        Ok(s)
    }

    fn allow_span(&mut self, start: u32, len: u32) {
        for m in start..start + len {
            let m = m % WEEK_MINUTES;
            self.minutes[m as usize / 64] |= 1 << (m % 64);
        }
    }

    /// Whether minute `m` of the week (0 = Monday 00:00) is allowed.
    pub fn allows(&self, m: u32) -> bool {
        let m = m % WEEK_MINUTES;
        self.minutes[m as usize / 64] & (1 << (m % 64)) != 0
    }

    /// The text it came from.
    pub fn text(&self) -> &str {
        &self.text
    }
}

/// `mon`, `mon-fri`, `fri-mon`, `daily` → day numbers (0 = Monday).
fn parse_days(s: &str) -> Option<Vec<u32>> {
    let day = |d: &str| DAYS.iter().position(|&x| x == d).map(|i| i as u32);
    let s = s.to_ascii_lowercase();
    if s == "daily" {
        return Some((0..7).collect());
    }
    match s.split_once('-') {
        None => day(&s).map(|d| vec![d]),
        Some((a, b)) => {
            let (a, b) = (day(a)?, day(b)?);
            let n = (b + 7 - a) % 7 + 1;
            Some((0..n).map(|i| (a + i) % 7).collect())
        }
    }
}

/// `HH:MM` → minutes since midnight (24:00 allowed, as an end).
fn parse_clock(s: &str) -> Option<u32> {
    let (h, m) = s.split_once(':')?;
    let (h, m): (u32, u32) = (h.parse().ok()?, m.parse().ok()?);
    (m < 60 && (h < 24 || (h == 24 && m == 0))).then_some(h * 60 + m)
}

/// How a worker behaves on a machine someone works at.
#[derive(Clone, Debug, PartialEq)]
pub struct MannersConfig {
    /// When it may render.
    pub schedule: Schedule,
    /// Pause while other processes use more than this share of the machine's CPU time
    /// (0–1); `None`: never pause for load.
    pub busy_threshold: Option<f32>,
    /// How long the load must stay above the threshold before pausing.
    pub busy_for: Duration,
    /// How long it must stay below half the threshold before resuming.
    pub quiet_for: Duration,
}

impl Default for MannersConfig {
    fn default() -> Self {
        Self {
            schedule: Schedule::default(),
            busy_threshold: None,
            busy_for: Duration::from_secs(5),
            quiet_for: Duration::from_secs(60),
        }
    }
}

/// Why a worker does not render now.
#[derive(Clone, Debug, PartialEq)]
pub enum PauseReason {
    /// The schedule does not allow this hour.
    Schedule,
    /// The machine's own user is busy: other processes' load, 0–1.
    Busy {
        /// The load that tipped it.
        load: f32,
    },
}

impl fmt::Display for PauseReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PauseReason::Schedule => f.write_str("outside the rendering schedule"),
            PauseReason::Busy { load } => write!(
                f,
                "the machine is busy: other processes use {:.0}% of its CPU",
                load * 100.0
            ),
        }
    }
}

/// One look at the machine.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observation {
    /// Monotonic time of the look.
    pub now: Duration,
    /// Local minute of the week (0 = Monday 00:00).
    pub week_minute: u32,
    /// Other processes' share of the machine's CPU time since the last look, 0–1.
    pub other_load: f32,
}

/// The pause decision, with its hysteresis.
#[derive(Clone, Debug)]
pub struct Manners {
    config: MannersConfig,
    /// Paused for load since this look.
    busy: bool,
    /// Since when the load has been above the threshold (while rendering).
    above_since: Option<Duration>,
    /// Since when the load has been below half the threshold (while paused for load).
    below_since: Option<Duration>,
}

impl Manners {
    /// Starts rendering-allowed, with no load history.
    pub fn new(config: MannersConfig) -> Self {
        Self {
            config,
            busy: false,
            above_since: None,
            below_since: None,
        }
    }

    /// New settings (a reload); the load history stays.
    pub fn set_config(&mut self, config: MannersConfig) {
        if config.busy_threshold.is_none() {
            self.busy = false;
        }
        self.config = config;
    }

    /// The settings in force.
    pub fn config(&self) -> &MannersConfig {
        &self.config
    }

    /// `None`: render. `Some(reason)`: pause.
    pub fn observe(&mut self, o: Observation) -> Option<PauseReason> {
        if let Some(t) = self.config.busy_threshold {
            if self.busy {
                if o.other_load < t / 2.0 {
                    let since = *self.below_since.get_or_insert(o.now);
                    if o.now.saturating_sub(since) >= self.config.quiet_for {
                        self.busy = false;
                        self.below_since = None;
                    }
                } else {
                    self.below_since = None;
                }
            } else if o.other_load > t {
                let since = *self.above_since.get_or_insert(o.now);
                if o.now.saturating_sub(since) >= self.config.busy_for {
                    self.busy = true;
                    self.above_since = None;
                }
            } else {
                self.above_since = None;
            }
        }
        if !self.config.schedule.allows(o.week_minute) {
            return Some(PauseReason::Schedule);
        }
        self.busy
            .then_some(PauseReason::Busy { load: o.other_load })
    }
}

/// What a job's scene is made of, for [`scene_memory_estimate`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SceneSize {
    /// Encoded bytes of its assets (held while the scene builds).
    pub asset_bytes: u64,
    /// Triangles in world space: each mesh counted once per shape that places it.
    pub triangles: u64,
    /// Their vertices, counted the same way.
    pub vertices: u64,
    /// Shapes, materials and lights (small, but each costs something).
    pub items: u64,
    /// Texels of its image maps once built (bytes), each image counted once.
    pub image_bytes: u64,
    /// Its measured BRDFs' tables once built (bytes), each counted once: at most four
    /// times the encoded table (the decoded copy, the sampling tables' integrals, and the
    /// RGB table, three times the spectra of a one-wavelength table).
    pub measured_bytes: u64,
    /// The pixel filter's sampling tables (bytes): a few KiB for any filter within
    /// [`rayfarm_core::filter::MAX_FILTER_RADIUS`], which the build checks first.
    pub filter_bytes: u64,
    /// Its media's grids once built (bytes): each NanoVDB grid's bricks and leaves (from
    /// the file's grid headers) plus the largest grid's inflated buffer, held while it
    /// decodes; `uniformgrid` and `rgbgrid` samples as the build copies them.
    pub grid_bytes: u64,
}

/// What `description` is made of: each mesh asset in `assets` decoded once for its
/// counts (one at a time, freed at once), counted once per shape that places it, each
/// image for the bytes its texels take once built (from its header: the build decodes
/// it, once), each measured BRDF for its built tables, and the filter's tables. An asset that is missing or does not decode
/// counts nothing here: the build reports it.
pub fn scene_size(description: &SceneDescription, assets: &AssetStore) -> SceneSize {
    let d = description;
    let mut counts: HashMap<AssetId, (u64, u64)> = HashMap::new();
    let mut size = SceneSize {
        asset_bytes: assets.total_bytes() as u64,
        items: (d.shapes.len() + d.materials.len() + d.lights.len()) as u64,
        filter_bytes: rayfarm_core::filter::Filter::table_bytes(&d.filter),
        ..SceneSize::default()
    };
    for shape in &d.shapes {
        // A patch as two triangles; a subdivision surface as what it will be built to
        // (each level quadruples the faces, and adds about as many vertices per face).
        let (asset, per_face, growth) = match &shape.kind {
            ShapeKind::Mesh { asset } => (asset, 3, 1),
            ShapeKind::Bilinear { asset } => (asset, 2, 1),
            ShapeKind::LoopSubdiv { asset, levels } => {
                (asset, 3, 4u64.saturating_pow((*levels).min(16)))
            }
            _ => continue,
        };
        let (t, v) = *counts.entry(*asset).or_insert_with(|| {
            assets
                .get(asset)
                .and_then(|b| MeshData::decode(b).ok())
                .map_or((0, 0), |m| {
                    (m.indices.len() as u64, m.positions.len() as u64)
                })
        });
        let faces = if per_face == 2 { t / 4 * 2 } else { t / 3 };
        size.triangles += faces.saturating_mul(growth);
        size.vertices += if growth > 1 {
            (faces / 2).saturating_mul(growth).max(v)
        } else {
            v
        };
    }
    let header = |id: &AssetId| {
        assets
            .get(id)
            .and_then(|b| ImageFile::from_asset(b).ok())
            .and_then(|f| f.header().ok())
    };
    for (id, kind) in d.referenced_assets() {
        if kind == AssetKind::Measured {
            size.measured_bytes += 4 * assets.get(&id).map_or(0, |b| b.len() as u64);
        }
        if kind == AssetKind::Image {
            size.image_bytes += header(&id).map_or(0, |h| h.built_bytes());
        }
    }
    size.grid_bytes = grid_bytes(d, assets);
    // An environment map holds its texels as floats beside its sampling tables (and a
    // portal's rectified image), not as the file stored them.
    for light in &d.lights {
        if let LightDesc::Environment(e) = light {
            let per = rayfarm_core::light::environment::BYTES_PER_TEXEL
                + if e.portal.is_some() {
                    rayfarm_core::light::portal::BYTES_PER_TEXEL
                } else {
                    0
                };
            size.image_bytes +=
                header(&e.asset).map_or(0, |h| u64::from(h.width) * u64::from(h.height) * per);
        }
        // So does a goniometric or projection light, beside its photon distribution.
        let photometric = match light {
            LightDesc::Goniometric(g) => Some(g.asset),
            LightDesc::Projection(p) => Some(p.asset),
            _ => None,
        };
        if let Some(id) = photometric {
            let per = rayfarm_core::light::photometric::BYTES_PER_TEXEL;
            size.image_bytes +=
                header(&id).map_or(0, |h| u64::from(h.width) * u64::from(h.height) * per);
        }
    }
    size
}

/// Bytes a built scene takes at its peak: the encoded assets, plus per triangle and
/// vertex what the build makes of them (world-space copies, per-triangle records, the
/// BVH), plus a fixed allowance for the renderer's own buffers. The per-triangle and
/// per-vertex figures come from a worker's peak resident memory rendering grids of
/// 180 k and 2 M triangles (82 and 772 MB: 379 bytes per triangle with its half
/// vertex), rounded up by about a tenth.
pub fn scene_memory_estimate(size: SceneSize) -> u64 {
    const PER_TRIANGLE: u64 = 320;
    const PER_VERTEX: u64 = 112;
    const PER_ITEM: u64 = 4 << 10;
    const FIXED: u64 = 64 << 20;
    size.asset_bytes
        .saturating_add(size.triangles.saturating_mul(PER_TRIANGLE))
        .saturating_add(size.vertices.saturating_mul(PER_VERTEX))
        .saturating_add(size.items.saturating_mul(PER_ITEM))
        .saturating_add(size.image_bytes)
        .saturating_add(size.measured_bytes)
        .saturating_add(size.filter_bytes)
        .saturating_add(size.grid_bytes)
        .saturating_add(FIXED)
}

/// [`SceneSize::grid_bytes`] of `d`.
fn grid_bytes(d: &SceneDescription, assets: &AssetStore) -> u64 {
    use rayfarm_core::description::MediumKind;
    use rayfarm_core::volume::nanovdb;
    let (mut total, mut inflated) = (0u64, 0u64);
    for m in &d.media {
        match &m.kind {
            MediumKind::UniformGrid(g) => total += 4 * g.density.len() as u64 * 3,
            MediumKind::RgbGrid(g) => {
                let n: u64 = g.n.iter().map(|&v| u64::from(v)).product();
                total += 32 * n * 3;
            }
            MediumKind::NanoVdb(v) => {
                let Some(entries) = assets.get(&v.asset).and_then(|b| nanovdb::entries(b).ok())
                else {
                    continue;
                };
                for name in [&v.density_grid, &v.temperature_grid] {
                    if let Some(e) = nanovdb::find(&entries, name) {
                        total = total.saturating_add(e.built_bytes());
                        inflated = inflated.max(e.grid_bytes);
                    }
                }
            }
            MediumKind::Homogeneous | MediumKind::Cloud(_) => {}
        }
    }
    total.saturating_add(inflated)
}

/// Why a worker declines a job, or `None` when `needed` bytes fit: in the machine's
/// available memory, and under the worker's own cap (`--max-memory-mib`) if it has one.
pub fn memory_refusal(needed: u64, available: u64, cap: Option<u64>) -> Option<String> {
    let mib = |b: u64| b as f64 / (1 << 20) as f64;
    if let Some(cap) = cap.filter(|&c| needed > c) {
        return Some(format!(
            "the scene needs about {:.0} MiB, more than this worker's limit of {:.0} MiB",
            mib(needed),
            mib(cap)
        ));
    }
    (needed > available).then(|| {
        format!(
            "the scene needs about {:.0} MiB, more than the {:.0} MiB free on this machine",
            mib(needed),
            mib(available)
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(day: u32, h: u32, m: u32) -> u32 {
        day * 24 * 60 + h * 60 + m
    }

    #[test]
    fn an_office_schedule_allows_evenings_nights_and_weekends_only() {
        let s = Schedule::parse("mon-fri 18:00-08:00, sat-sun all").unwrap();
        assert!(!s.allows(at(0, 9, 0)), "Monday 09:00 is office hours");
        assert!(!s.allows(at(0, 17, 59)));
        assert!(s.allows(at(0, 18, 0)));
        assert!(s.allows(at(1, 7, 59)), "Monday's night runs into Tuesday");
        assert!(!s.allows(at(1, 8, 0)), "the end is exclusive");
        assert!(s.allows(at(5, 12, 0)) && s.allows(at(6, 23, 59)));
        // Friday night runs into Saturday, Sunday night does not run into Monday.
        assert!(s.allows(at(5, 3, 0)));
        assert!(!s.allows(at(0, 3, 0)), "no entry starts on Sunday evening");
    }

    #[test]
    fn ranges_wrap_round_the_week_and_always_and_never_mean_what_they_say() {
        let s = Schedule::parse("fri-mon 12:00-13:00").unwrap();
        for d in [4, 5, 6, 0] {
            assert!(s.allows(at(d, 12, 30)), "day {d}");
        }
        assert!(!s.allows(at(1, 12, 30)));
        let sun_night = Schedule::parse("sun 22:00-02:00").unwrap();
        assert!(
            sun_night.allows(at(0, 1, 0)),
            "wraps from Sunday into Monday"
        );
        assert!((0..WEEK_MINUTES).all(|m| Schedule::default().allows(m)));
        assert!((0..WEEK_MINUTES).all(|m| !Schedule::parse("never").unwrap().allows(m)));
        let daily = Schedule::parse("daily 00:00-24:00").unwrap();
        assert!((0..WEEK_MINUTES).all(|m| daily.allows(m)));
    }

    #[test]
    fn a_bad_schedule_is_refused_naming_the_entry() {
        for (text, bad) in [
            ("mon-fri 18:00-08:00, sat", "sat"),
            ("someday all", "someday all"),
            ("mon 25:00-26:00", "mon 25:00-26:00"),
            ("mon 9-17", "mon 9-17"),
            ("mon 09:60-10:00", "mon 09:60-10:00"),
        ] {
            let e = Schedule::parse(text).unwrap_err();
            assert_eq!(e.entry, bad, "{text}: {e}");
        }
    }

    fn busy_config() -> MannersConfig {
        MannersConfig {
            busy_threshold: Some(0.4),
            busy_for: Duration::from_secs(3),
            quiet_for: Duration::from_secs(10),
            ..MannersConfig::default()
        }
    }

    fn look(m: &mut Manners, secs: u64, load: f32) -> Option<PauseReason> {
        m.observe(Observation {
            now: Duration::from_secs(secs),
            week_minute: 0,
            other_load: load,
        })
    }

    #[test]
    fn a_short_burst_does_not_pause_but_sustained_load_does() {
        let mut m = Manners::new(busy_config());
        assert_eq!(look(&mut m, 0, 0.9), None);
        assert_eq!(look(&mut m, 2, 0.9), None);
        assert_eq!(
            look(&mut m, 3, 0.1),
            None,
            "the burst ended before busy_for"
        );
        assert_eq!(look(&mut m, 4, 0.9), None, "the clock starts again");
        assert_eq!(look(&mut m, 6, 0.9), None);
        assert_eq!(look(&mut m, 7, 0.8), Some(PauseReason::Busy { load: 0.8 }));
    }

    #[test]
    fn a_paused_worker_resumes_only_after_a_long_enough_quiet_below_half_the_threshold() {
        let mut m = Manners::new(busy_config());
        look(&mut m, 0, 0.9);
        assert!(look(&mut m, 3, 0.9).is_some());
        // Between half the threshold and the threshold: still busy (hysteresis).
        assert!(look(&mut m, 10, 0.3).is_some());
        assert!(look(&mut m, 30, 0.3).is_some());
        assert!(look(&mut m, 31, 0.1).is_some(), "quiet starts now");
        assert!(look(&mut m, 35, 0.1).is_some());
        assert!(look(&mut m, 36, 0.5).is_some(), "a burst resets the quiet");
        assert!(look(&mut m, 37, 0.1).is_some());
        assert!(look(&mut m, 46, 0.1).is_some());
        assert_eq!(look(&mut m, 47, 0.1), None);
    }

    #[test]
    fn the_schedule_pauses_whatever_the_load_and_no_threshold_never_pauses_for_load() {
        let mut m = Manners::new(MannersConfig {
            schedule: Schedule::parse("mon 00:00-01:00").unwrap(),
            ..MannersConfig::default()
        });
        let o = |minute, load| Observation {
            now: Duration::from_secs(minute as u64 * 60),
            week_minute: minute,
            other_load: load,
        };
        assert_eq!(m.observe(o(30, 1.0)), None);
        assert_eq!(m.observe(o(90, 0.0)), Some(PauseReason::Schedule));
        for minute in 0..60 {
            assert_eq!(m.observe(o(minute, 1.0)), None);
        }
    }

    #[test]
    fn a_reload_that_drops_the_threshold_resumes_at_once() {
        let mut m = Manners::new(busy_config());
        look(&mut m, 0, 0.9);
        assert!(look(&mut m, 3, 0.9).is_some());
        m.set_config(MannersConfig::default());
        assert_eq!(look(&mut m, 4, 0.9), None);
    }

    #[test]
    fn a_mesh_placed_twice_counts_twice_and_its_bytes_once() {
        let src = r#"
            LookAt 0 0 5  0 0 0  0 1 0
            Camera "perspective"
            WorldBegin
            AttributeBegin
              Translate 1 0 0
              Shape "trianglemesh" "integer indices" [0 1 2 0 2 3]
                "point3 P" [0 0 0  1 0 0  1 1 0  0 1 0]
            AttributeEnd
            Shape "sphere" "float radius" 1
        "#;
        let parsed =
            rayfarm_core::parse::parse_pbrt_str(src, std::path::Path::new("t.pbrt")).unwrap();
        let mut d = parsed.description.clone();
        let one = scene_size(&d, &parsed.assets);
        assert_eq!((one.triangles, one.vertices), (2, 4));
        assert_eq!(one.asset_bytes, parsed.assets.total_bytes() as u64);
        // pbrt's default filter, a Gaussian of radius 1.5: 192 bins an axis, f and CDF.
        assert_eq!(one.filter_bytes, 2 * (2 * 192 + 1) * 4);
        let mesh = d.shapes[0].clone();
        d.shapes.push(mesh);
        let two = scene_size(&d, &parsed.assets);
        assert_eq!((two.triangles, two.vertices), (4, 8));
        assert_eq!(two.asset_bytes, one.asset_bytes);
        assert_eq!(two.items, one.items + 1);
        // Without its assets the meshes count nothing (the build will say why).
        let none = scene_size(&d, &AssetStore::default());
        assert_eq!((none.triangles, none.asset_bytes), (0, 0));
    }

    #[test]
    fn an_image_counts_its_built_texels_once() {
        let dir = tempfile::tempdir().unwrap();
        // A 3 × 2 grey float map: 6 texels of 4 bytes once built.
        let mut pfm = b"Pf\n3 2\n-1\n".to_vec();
        pfm.extend(std::iter::repeat_n(0.5f32.to_le_bytes(), 6).flatten());
        std::fs::write(dir.path().join("m.pfm"), pfm).unwrap();
        let scene = dir.path().join("t.pbrt");
        std::fs::write(
            &scene,
            "Camera \"perspective\" WorldBegin\n\
             Texture \"a\" \"spectrum\" \"imagemap\" \"string filename\" \"m.pfm\"\n\
             Texture \"b\" \"float\" \"imagemap\" \"string filename\" \"m.pfm\"\n\
             Material \"diffuse\" \"texture reflectance\" \"a\" Shape \"sphere\"",
        )
        .unwrap();
        let parsed = rayfarm_core::parse::parse_pbrt_file(&scene).unwrap();
        let size = scene_size(&parsed.description, &parsed.assets);
        assert_eq!(size.image_bytes, 24);
        assert!(
            scene_memory_estimate(size)
                > scene_memory_estimate(SceneSize {
                    image_bytes: 0,
                    ..size
                })
        );
    }

    #[test]
    fn a_nanovdb_file_counts_its_built_grids() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../core/tests/data/pbrt_v4/medium_nanovdb.pbrt");
        let parsed = rayfarm_core::parse::parse_pbrt_file(&path).unwrap();
        let size = scene_size(&parsed.description, &parsed.assets);
        // Its density grid alone: 27 leaves of 512 values on 3³ bricks.
        assert!(size.grid_bytes > 27 * 2048, "{}", size.grid_bytes);
        assert!(
            scene_memory_estimate(size)
                > scene_memory_estimate(SceneSize {
                    grid_bytes: 0,
                    ..size
                })
        );
    }

    #[test]
    fn a_measured_brdf_counts_its_built_tables_once() {
        use rayfarm_core::bsdf::measured::synth;
        let dir = tempfile::tempdir().unwrap();
        let res = synth::Resolution {
            theta: 3,
            vndf: 6,
            values: 4,
        };
        let table = synth::lambertian(&[(400.0, 0.5), (700.0, 0.5)], res);
        std::fs::write(dir.path().join("m.bsdf"), table.to_tensor_file()).unwrap();
        let scene = dir.path().join("t.pbrt");
        std::fs::write(
            &scene,
            "WorldBegin\nMaterial \"measured\" \"string filename\" \"m.bsdf\"\n\
             Shape \"sphere\"\nShape \"sphere\"",
        )
        .unwrap();
        let parsed = rayfarm_core::parse::parse_pbrt_file(&scene).unwrap();
        let size = scene_size(&parsed.description, &parsed.assets);
        assert_eq!(size.measured_bytes, 4 * table.encode().len() as u64);
        assert!(
            scene_memory_estimate(size)
                > scene_memory_estimate(SceneSize {
                    measured_bytes: 0,
                    ..size
                })
        );
    }

    #[test]
    fn memory_is_refused_when_the_scene_exceeds_free_memory_or_the_cap() {
        let mib = 1u64 << 20;
        // A million triangles on half a million vertices, 16 MiB encoded.
        let need = scene_memory_estimate(SceneSize {
            asset_bytes: 16 * mib,
            triangles: 1_000_000,
            vertices: 500_000,
            items: 3,
            image_bytes: 0,
            measured_bytes: 0,
            filter_bytes: 0,
            grid_bytes: 0,
        });
        assert!(
            need > 430 * mib && need < 445 * mib,
            "{need}: 16 + 305 + 53 + 64 MiB"
        );
        assert_eq!(memory_refusal(need, 8 << 30, None), None);
        let r = memory_refusal(need, 256 * mib, None).unwrap();
        assert!(r.contains("439 MiB") && r.contains("256 MiB free"), "{r}");
        let r = memory_refusal(need, 8 << 30, Some(300 * mib)).unwrap();
        assert!(r.contains("limit of 300 MiB"), "{r}");
    }
}
