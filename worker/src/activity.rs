//! The machine's side of good manners: how busy its other processes are, what time of
//! the week it is, and this process's nice level.
//!
//! Owns reading `/proc/stat` and this process's CPU time, local time, and
//! `setpriority`. The decisions are in [`crate::manners`]; this module only measures
//! (and behind [`Activity`], so tests can play a busy user).

use std::time::{Duration, Instant};

/// Where the worker's manners look. [`MachineActivity`] reads the real machine; tests
/// pass their own.
pub trait Activity: Send + Sync {
    /// Other processes' share of the machine's CPU time since the previous call (0–1;
    /// 0 on the first call).
    fn other_load(&mut self) -> f32;
    /// Local minute of the week, 0 = Monday 00:00.
    fn week_minute(&self) -> u32;
    /// Monotonic now.
    fn now(&self) -> Duration;
}

/// The real machine: `/proc/stat` for every process, [`rayfarm_core::cputime`] for
/// ours, local time from the C library (so `/etc/localtime` or `$TZ`).
#[derive(Debug)]
pub struct MachineActivity {
    start: Instant,
    /// (busy ticks, all ticks) of every CPU at the last look.
    last_stat: Option<(u64, u64)>,
    /// Our CPU time at the last look.
    last_own: Duration,
    /// Clock ticks per second (`USER_HZ`).
    hz: f64,
}

impl Default for MachineActivity {
    fn default() -> Self {
        Self::new()
    }
}

impl MachineActivity {
    /// Starts measuring now.
    pub fn new() -> Self {
        // SAFETY: sysconf has no preconditions.
        let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
        Self {
            start: Instant::now(),
            last_stat: None,
            last_own: Duration::ZERO,
            hz: if hz > 0 { hz as f64 } else { 100.0 },
        }
    }
}

impl Activity for MachineActivity {
    fn other_load(&mut self) -> f32 {
        let Some(now) = std::fs::read_to_string("/proc/stat")
            .ok()
            .and_then(|s| parse_proc_stat(&s))
        else {
            return 0.0;
        };
        let own = process_cpu_time();
        let load = match self.last_stat {
            Some(last) => other_share(last, now, (own - self.last_own).as_secs_f64() * self.hz),
            None => 0.0,
        };
        self.last_stat = Some(now);
        self.last_own = own;
        load
    }

    fn week_minute(&self) -> u32 {
        local_week_minute()
    }

    fn now(&self) -> Duration {
        self.start.elapsed()
    }
}

/// The first line of `/proc/stat` (`cpu  user nice system idle iowait irq softirq
/// steal …`) → (busy ticks, all ticks). Idle and iowait are not busy; guest time is
/// already inside user time.
pub fn parse_proc_stat(text: &str) -> Option<(u64, u64)> {
    let line = text.lines().find(|l| l.starts_with("cpu "))?;
    let v: Vec<u64> = line
        .split_whitespace()
        .skip(1)
        .take(8)
        .map(|x| x.parse().ok())
        .collect::<Option<_>>()?;
    if v.len() < 4 {
        return None;
    }
    let idle = v[3] + v.get(4).copied().unwrap_or(0);
    let all: u64 = v.iter().sum();
    Some((all - idle, all))
}

/// Others' share of the machine between two `/proc/stat` readings, given our own CPU
/// ticks in between.
pub fn other_share(before: (u64, u64), after: (u64, u64), own_ticks: f64) -> f32 {
    let busy = after.0.saturating_sub(before.0) as f64;
    let all = after.1.saturating_sub(before.1) as f64;
    if all <= 0.0 {
        return 0.0;
    }
    ((busy - own_ticks).max(0.0) / all).clamp(0.0, 1.0) as f32
}

/// `MemAvailable` from `/proc/meminfo`, in bytes: what a new scene may take without
/// pushing the desktop's programs into swap. `None` where there is no such file.
pub fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    parse_meminfo(&text)
}

fn parse_meminfo(text: &str) -> Option<u64> {
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// CPU time this process used, all threads.
fn process_cpu_time() -> Duration {
    rayfarm_core::cputime::process_cpu_s().map_or(Duration::ZERO, Duration::from_secs_f64)
}

/// Local minute of the week, 0 = Monday 00:00.
fn local_week_minute() -> u32 {
    // SAFETY: time(NULL) has no preconditions; localtime_r writes into `tm`, which we own.
    unsafe {
        let t = libc::time(std::ptr::null_mut());
        let mut tm: libc::tm = std::mem::zeroed();
        if libc::localtime_r(&t, &mut tm).is_null() {
            return 0;
        }
        // tm_wday: 0 = Sunday.
        let day = (tm.tm_wday as u32 + 6) % 7;
        day * 24 * 60 + tm.tm_hour as u32 * 60 + tm.tm_min as u32
    }
}

/// Sets every thread of this process to nice level `nice` (Linux keeps one per
/// thread, and threads inherit it from their creator: the render threads may already
/// run). Raising the level needs no privilege; lowering it does.
pub fn set_nice(nice: i32) -> std::io::Result<()> {
    let tids: Vec<libc::id_t> = std::fs::read_dir("/proc/self/task")?
        .filter_map(|e| e.ok()?.file_name().to_str()?.parse().ok())
        .collect();
    for tid in tids {
        // SAFETY: setpriority takes plain integers.
        let r = unsafe { libc::setpriority(libc::PRIO_PROCESS, tid, nice) };
        if r != 0 {
            let e = std::io::Error::last_os_error();
            // A thread that exited meanwhile is no failure.
            if e.raw_os_error() != Some(libc::ESRCH) {
                return Err(e);
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn proc_stat_counts_everything_but_idle_and_iowait_as_busy() {
        let text = "cpu  100 5 50 800 40 3 2 0 0 0\ncpu0 1 2 3 4 5 6 7 8 9 10\nintr 1\n";
        assert_eq!(parse_proc_stat(text), Some((160, 1000)));
        assert_eq!(parse_proc_stat("intr 1\n"), None);
        assert_eq!(parse_proc_stat("cpu  1 x 3 4\n"), None);
    }

    #[test]
    fn available_memory_is_read_in_kib_from_meminfo() {
        let text = "MemTotal:       16000000 kB\nMemFree: 100 kB\nMemAvailable:    8000000 kB\n";
        assert_eq!(parse_meminfo(text), Some(8_000_000 * 1024));
        assert_eq!(parse_meminfo("MemTotal: 1 kB\n"), None);
    }

    #[test]
    fn our_own_cpu_time_is_taken_out_of_the_machines_load() {
        // 1,000 ticks passed; 600 were busy, 500 of them ours.
        let share = other_share((0, 0), (600, 1000), 500.0);
        assert!((share - 0.1).abs() < 1e-6, "{share}");
        // Our reading can run a little ahead of /proc/stat's: never below zero.
        assert_eq!(other_share((0, 0), (100, 1000), 150.0), 0.0);
        assert_eq!(other_share((5, 5), (5, 5), 0.0), 0.0);
    }

    #[test]
    fn this_machine_reports_a_load_share_and_a_minute_of_the_week() {
        let mut a = MachineActivity::new();
        assert_eq!(a.other_load(), 0.0, "the first look has no interval");
        let l = a.other_load();
        assert!((0.0..=1.0).contains(&l), "{l}");
        assert!(a.week_minute() < crate::manners::WEEK_MINUTES);
    }

    #[test]
    fn raising_the_nice_level_applies_to_every_thread() {
        // In a child thread's own process it would be cleaner; a test process may
        // raise its nice level freely (it only lowers priority).
        let current = unsafe { libc::getpriority(libc::PRIO_PROCESS, 0) };
        let target = (current + 1).min(19);
        let t = std::thread::spawn(|| std::thread::sleep(Duration::from_millis(200)));
        set_nice(target).unwrap();
        assert_eq!(unsafe { libc::getpriority(libc::PRIO_PROCESS, 0) }, target);
        t.join().unwrap();
    }
}
