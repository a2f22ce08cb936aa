//! Render threads: one bucket per thread, rendered row by row, fed from a queue the
//! daemon can take back.
//!
//! The daemon pushes tasks and receives finished blocks on a channel; it may pull
//! queued (not yet started) tasks back out, for a drain, a dropped job, a shrink or a
//! cancel. A started task is steered through its [`Control`]: the daemon can move its
//! end up (shrink), taking effect at the next row boundary, or abandon it, which the
//! renderer sees within a few dozen samples of a pixel. After each row a thread sleeps
//! as long as the CPU limit asks. A task that panics is caught and reported with its
//! message ([`Done::panic`]); the thread goes on with the next. No sockets here.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use rayfarm_core::{Bucket, PixelBlock};
use rayfarm_protocol::{JobId, LeaseId};
use tokio::sync::mpsc;

use crate::render::BuiltScene;

/// A bucket to render.
pub(crate) struct Task {
    /// Which connection it belongs to; results of an older session are dropped.
    pub(crate) session: u64,
    pub(crate) lease: LeaseId,
    pub(crate) job: JobId,
    pub(crate) bucket: Bucket,
    pub(crate) scene: Arc<dyn BuiltScene>,
    /// Shared with the daemon, which keeps its own handle to steer the task.
    pub(crate) control: Arc<Control>,
}

/// A task's state, shared by its render thread and the daemon.
#[derive(Debug)]
pub(crate) struct Control {
    /// `stop << 32 | next`, both absolute image rows: `next` is the first row not yet
    /// started, `stop` the row the thread stops before. One word, so that the daemon's
    /// shrink and the thread's claim of the next row cannot cross; invariant
    /// `y0 <= next <= stop <= y1`. The thread finishes when `next == stop`.
    rows: AtomicU64,
    /// Rows finished, from the top; read for progress reports.
    rows_done: AtomicU32,
    /// A render thread has taken the task from the queue.
    started: AtomicBool,
    /// Set by a cancel: the renderer stops within a few dozen samples and nothing is sent.
    cancelled: AtomicBool,
}

fn pack(stop: u32, next: u32) -> u64 {
    (stop as u64) << 32 | next as u64
}

fn unpack(rows: u64) -> (u32, u32) {
    ((rows >> 32) as u32, rows as u32)
}

impl Control {
    /// A task for `bucket`, nothing started, to run to its last row.
    pub(crate) fn new(bucket: &Bucket) -> Self {
        Self {
            rows: AtomicU64::new(pack(bucket.rect.y1, bucket.rect.y0)),
            rows_done: AtomicU32::new(0),
            started: AtomicBool::new(false),
            cancelled: AtomicBool::new(false),
        }
    }

    /// Whether a render thread has taken the task.
    pub(crate) fn started(&self) -> bool {
        self.started.load(Ordering::Relaxed)
    }

    /// Rows finished so far.
    pub(crate) fn rows_done(&self) -> u32 {
        self.rows_done.load(Ordering::Relaxed)
    }

    /// Asks the thread to stop before row `rows_end`; returns the row it will stop
    /// before: `rows_end`, or the first row not yet started if that is later, and never
    /// later than the current end (so a finished task answers its end).
    pub(crate) fn shrink(&self, rows_end: u32) -> u32 {
        let mut end = 0;
        let _ = self
            .rows
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |rows| {
                let (stop, next) = unpack(rows);
                end = rows_end.max(next).min(stop);
                (end != stop).then(|| pack(end, next))
            });
        end
    }

    /// Abandons the task within a few dozen samples; nothing will be sent for it.
    pub(crate) fn cancel(&self) {
        self.cancelled.store(true, Ordering::Release);
    }

    /// Whether the task was cancelled.
    fn is_cancelled(&self) -> bool {
        self.cancelled.load(Ordering::Acquire)
    }

    /// Claims the next row to render, or `None` when the task is over.
    fn claim_row(&self) -> Option<u32> {
        if self.is_cancelled() {
            return None;
        }
        self.rows
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |rows| {
                let (stop, next) = unpack(rows);
                (next < stop).then(|| pack(stop, next + 1))
            })
            .ok()
            .map(|rows| unpack(rows).1)
    }
}

/// A task that left its render thread.
pub(crate) struct Done {
    pub(crate) session: u64,
    pub(crate) lease: LeaseId,
    pub(crate) job: JobId,
    /// The rows rendered, `[y0, stop)` (`bucket.rect.y1` is where it stopped);
    /// `None` when the task was cancelled or panicked.
    pub(crate) block: Option<PixelBlock>,
    /// What the renderer's panic said, when it panicked.
    pub(crate) panic: Option<String>,
    /// Wall-clock time on the thread, CPU-limit sleeps included.
    pub(crate) render_ns: u64,
}

struct Queue {
    tasks: VecDeque<Task>,
    /// Set on drop: threads exit once the queue is empty.
    closed: bool,
}

/// The pool. Dropping it lets the threads finish what they hold and exit.
pub(crate) struct Pool {
    shared: Arc<(Mutex<Queue>, Condvar)>,
}

impl Pool {
    /// Starts `threads` render threads sending results to `done`, each busy at most
    /// `cpu_limit` percent of the time (1–100).
    pub(crate) fn new(threads: usize, cpu_limit: u32, done: mpsc::UnboundedSender<Done>) -> Self {
        let shared = Arc::new((
            Mutex::new(Queue {
                tasks: VecDeque::new(),
                closed: false,
            }),
            Condvar::new(),
        ));
        for i in 0..threads.max(1) {
            let shared = shared.clone();
            let done = done.clone();
            std::thread::Builder::new()
                .name(format!("render-{i}"))
                .spawn(move || render_loop(&shared, cpu_limit, &done))
                .expect("spawning a render thread");
        }
        Self { shared }
    }

    /// Queues a task.
    pub(crate) fn push(&self, task: Task) {
        let (q, cv) = &*self.shared;
        q.lock().expect("pool lock").tasks.push_back(task);
        cv.notify_one();
    }

    /// Takes back every queued task for which `pred` holds.
    pub(crate) fn take_queued(&self, mut pred: impl FnMut(&Task) -> bool) -> Vec<Task> {
        let (q, _) = &*self.shared;
        let mut q = q.lock().expect("pool lock");
        let (taken, kept): (Vec<Task>, Vec<Task>) = q.tasks.drain(..).partition(|t| pred(t));
        q.tasks = kept.into();
        taken
    }
}

impl Drop for Pool {
    fn drop(&mut self) {
        let (q, cv) = &*self.shared;
        q.lock().expect("pool lock").closed = true;
        cv.notify_all();
    }
}

/// Sleeps shorter than this are saved up: the OS oversleeps short ones by a large share.
const MIN_SLEEP: Duration = Duration::from_millis(2);

/// How long to sleep after `busy` of work so that busy / (busy + sleep) = `percent` / 100.
pub(crate) fn duty_sleep(busy: Duration, percent: u32) -> Duration {
    let p = percent.clamp(1, 100);
    busy * (100 - p) / p
}

fn render_loop(
    shared: &(Mutex<Queue>, Condvar),
    cpu_limit: u32,
    done: &mpsc::UnboundedSender<Done>,
) {
    let (q, cv) = shared;
    // Sleep owed under the CPU limit, carried from row to row and task to task.
    let mut owed = Duration::ZERO;
    loop {
        let task = {
            let mut g = q.lock().expect("pool lock");
            loop {
                if let Some(t) = g.tasks.pop_front() {
                    break t;
                }
                if g.closed {
                    return;
                }
                g = cv.wait(g).expect("pool lock");
            }
        };
        let start = Instant::now();
        // A scene that makes the renderer panic fails its job; the thread lives on.
        let rendered = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            render_task(&task, cpu_limit, &mut owed)
        }));
        let (block, panic) = match rendered {
            Ok(block) => (block, None),
            Err(p) => (None, Some(panic_message(&*p))),
        };
        let sent = done.send(Done {
            session: task.session,
            lease: task.lease,
            job: task.job,
            block,
            panic,
            render_ns: start.elapsed().as_nanos() as u64,
        });
        if sent.is_err() {
            return;
        }
    }
}

/// What a caught panic said (its message when it has one).
pub(crate) fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "a panic without a message".to_string()
    }
}

/// Renders the task's rows until its control says stop; `None` if cancelled (a row cut
/// short is dropped). After each row, sleeps off what the CPU limit makes it owe once
/// that reaches [`MIN_SLEEP`] (oversleeping is paid back from the debt).
fn render_task(task: &Task, cpu_limit: u32, owed: &mut Duration) -> Option<PixelBlock> {
    let control = &task.control;
    control.started.store(true, Ordering::Relaxed);
    let mut block = PixelBlock::new(task.bucket);
    block.pixels.clear();
    let mut end = task.bucket.rect.y0;
    let cancelled = || control.is_cancelled();
    while let Some(y) = control.claim_row() {
        let row_start = Instant::now();
        let row = task.scene.render_row_until(&task.bucket, y, &cancelled)?;
        block.pixels.extend(row);
        control.rows_done.fetch_add(1, Ordering::Relaxed);
        end = y + 1;
        *owed += duty_sleep(row_start.elapsed(), cpu_limit);
        if *owed >= MIN_SLEEP {
            let slept = Instant::now();
            std::thread::sleep(*owed);
            *owed = owed.saturating_sub(slept.elapsed());
        }
    }
    if control.is_cancelled() {
        return None;
    }
    block.bucket.rect.y1 = end;
    Some(block)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{FakeRenderer, Renderer};
    use rayfarm_core::{Rect, SampleRange};

    const BUCKET: Bucket = Bucket {
        rect: Rect {
            x0: 2,
            y0: 4,
            x1: 10,
            y1: 12,
        },
        samples: SampleRange { start: 0, end: 2 },
    };

    fn fake(ns_per_sample: u64) -> Arc<dyn BuiltScene> {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/testdata/sphere.pbrt");
        let parsed = rayfarm_core::parse::parse_pbrt_file(std::path::Path::new(path)).unwrap();
        FakeRenderer { ns_per_sample }
            .build(&parsed.description, &parsed.assets)
            .unwrap()
    }

    fn task(scene: Arc<dyn BuiltScene>) -> Task {
        Task {
            session: 1,
            lease: LeaseId(1),
            job: JobId(1),
            bucket: BUCKET,
            scene,
            control: Arc::new(Control::new(&BUCKET)),
        }
    }

    /// A task on a fresh thread's state (no sleep owed).
    fn render(t: &Task, cpu_limit: u32) -> Option<PixelBlock> {
        let mut owed = Duration::ZERO;
        render_task(t, cpu_limit, &mut owed)
    }

    #[test]
    fn duty_sleep_keeps_busy_at_the_given_share() {
        let ms = Duration::from_millis;
        assert_eq!(duty_sleep(ms(10), 100), Duration::ZERO);
        assert_eq!(duty_sleep(ms(10), 25), ms(30));
        assert_eq!(duty_sleep(ms(10), 50), ms(10));
        assert_eq!(duty_sleep(ms(10), 1), ms(990));
        // Out-of-range limits are clamped, never a division by zero.
        assert_eq!(duty_sleep(ms(10), 0), ms(990));
        assert_eq!(duty_sleep(ms(10), 250), Duration::ZERO);
    }

    #[test]
    fn a_task_renders_the_same_block_as_one_call() {
        let scene = fake(0);
        let t = task(scene.clone());
        assert_eq!(render(&t, 100), Some(scene.render(&BUCKET)));
        assert!(t.control.started());
        assert_eq!(t.control.rows_done(), 8);
    }

    #[test]
    fn shrink_moves_the_end_but_never_above_a_started_row_or_the_end() {
        let c = Control::new(&BUCKET);
        assert_eq!(c.claim_row(), Some(4));
        assert_eq!(c.claim_row(), Some(5));
        // Row 5 is started: the earliest stop is 6.
        assert_eq!(c.shrink(5), 6);
        // A later shrink cannot move the end back out.
        assert_eq!(c.shrink(11), 6);
        assert_eq!(c.claim_row(), None);
        let c = Control::new(&BUCKET);
        assert_eq!(c.shrink(9), 9);
        assert_eq!((4..9).map(|_| c.claim_row().unwrap()).last(), Some(8));
        assert_eq!(c.claim_row(), None);
        // Finished: the answer is where it ended.
        assert_eq!(c.shrink(7), 9);
    }

    #[test]
    fn a_shrunk_task_sends_only_the_kept_rows() {
        let scene = fake(0);
        let t = task(scene.clone());
        assert_eq!(t.control.shrink(7), 7);
        let block = render(&t, 100).unwrap();
        let kept = Bucket {
            rect: Rect {
                y1: 7,
                ..BUCKET.rect
            },
            ..BUCKET
        };
        assert_eq!(block, scene.render(&kept));
    }

    #[test]
    fn a_cancelled_task_sends_nothing() {
        let t = task(fake(0));
        t.control.cancel();
        assert_eq!(render(&t, 100), None);
        assert_eq!(t.control.rows_done(), 0);
    }

    /// A scene whose rows end only when told to stop (a pixel of endless samples), or
    /// whose renderer panics.
    enum Hostile {
        Endless,
        Panics,
    }

    impl BuiltScene for Hostile {
        fn render(&self, _: &Bucket) -> PixelBlock {
            panic!("a renderer bug")
        }

        fn render_row_until(
            &self,
            bucket: &Bucket,
            y: u32,
            stop: &dyn Fn() -> bool,
        ) -> Option<Vec<rayfarm_core::PixelSums>> {
            match self {
                Hostile::Panics => Some(self.render_row(bucket, y)),
                Hostile::Endless => loop {
                    if stop() {
                        return None;
                    }
                    std::thread::sleep(Duration::from_millis(1));
                },
            }
        }
    }

    /// The next task out of the pool, within 30 s.
    fn next_done(rx: &mut mpsc::UnboundedReceiver<Done>) -> Done {
        let start = Instant::now();
        loop {
            if let Ok(d) = rx.try_recv() {
                return d;
            }
            assert!(
                start.elapsed() < Duration::from_secs(30),
                "no task left the pool"
            );
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    #[test]
    fn a_panicking_task_is_reported_and_its_thread_renders_the_next() {
        let (tx, mut rx) = mpsc::unbounded_channel();
        let pool = Pool::new(1, 100, tx);
        pool.push(task(Arc::new(Hostile::Panics)));
        let d = next_done(&mut rx);
        assert_eq!(
            (d.block, d.panic.as_deref()),
            (None, Some("a renderer bug"))
        );
        let scene = fake(0);
        pool.push(task(scene.clone()));
        let d = next_done(&mut rx);
        assert_eq!(d.block, Some(scene.render(&BUCKET)));
        assert_eq!(d.panic, None);
    }

    #[test]
    fn a_cancel_reaches_a_row_that_would_never_end() {
        let (tx, mut rx) = mpsc::unbounded_channel();
        let pool = Pool::new(1, 100, tx);
        let t = task(Arc::new(Hostile::Endless));
        let control = t.control.clone();
        pool.push(t);
        while !control.started() {
            std::thread::sleep(Duration::from_millis(1));
        }
        control.cancel();
        let d = next_done(&mut rx);
        assert_eq!((d.block, d.panic), (None, None));
    }

    #[test]
    fn cpu_limit_of_25_percent_makes_a_bucket_take_about_four_times_as_long() {
        // 8 rows of 8 pixels × 2 samples at 0.5 ms a sample: 8 ms a row, 64 ms a bucket.
        let scene = fake(500_000);
        let time = |limit| {
            let start = Instant::now();
            render(&task(scene.clone()), limit).unwrap();
            start.elapsed().as_secs_f64()
        };
        // Timings on a shared machine are noisy (a preempted spin inflates one run):
        // one attempt of three in range is enough; without the limit all three fail.
        let mut seen = Vec::new();
        for _ in 0..3 {
            let (full, quarter) = (time(100), time(25));
            let ratio = quarter / full;
            if (2.5..8.0).contains(&ratio) {
                return;
            }
            seen.push(format!(
                "25 % {quarter:.4} s / 100 % {full:.4} s = {ratio:.2}"
            ));
        }
        panic!("never about 4×: {seen:?}");
    }
}
