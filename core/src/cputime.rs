//! CPU time of this thread or this process, for benchmarks and the simulator's account
//! of the scheduler's cost: on a shared machine, wall time measures the neighbours too.
//!
//! Linux only (`clock_gettime`, nanosecond resolution); `None` elsewhere, where callers
//! fall back to wall time. It measures; it must not decide anything.

/// CPU seconds the calling thread has used so far.
pub fn thread_cpu_s() -> Option<f64> {
    #[cfg(target_os = "linux")]
    {
        clock(libc::CLOCK_THREAD_CPUTIME_ID)
    }
    #[cfg(not(target_os = "linux"))]
    None
}

/// CPU seconds every thread of this process has used so far (ended ones included).
pub fn process_cpu_s() -> Option<f64> {
    #[cfg(target_os = "linux")]
    {
        clock(libc::CLOCK_PROCESS_CPUTIME_ID)
    }
    #[cfg(not(target_os = "linux"))]
    None
}

#[cfg(target_os = "linux")]
fn clock(id: libc::clockid_t) -> Option<f64> {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec for the call's duration.
    let rc = unsafe { libc::clock_gettime(id, &mut ts) };
    (rc == 0).then_some(ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9)
}

#[cfg(all(test, target_os = "linux"))]
mod tests {
    use super::*;

    #[test]
    fn busy_work_advances_thread_and_process_cpu_time() {
        let (t0, p0) = (thread_cpu_s().unwrap(), process_cpu_s().unwrap());
        let mut x = 0u64;
        for i in 0..20_000_000u64 {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(i);
        }
        std::hint::black_box(x);
        let (t1, p1) = (thread_cpu_s().unwrap(), process_cpu_s().unwrap());
        assert!(t1 > t0 && p1 > p0, "thread {t0}→{t1}, process {p0}→{p1}");
        assert!(p1 - p0 >= (t1 - t0) * 0.5);
    }
}
