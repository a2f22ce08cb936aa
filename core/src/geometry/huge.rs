//! Backing the BVH's big arrays with huge pages where the OS offers them.
//!
//! Owns [`huge_copy`]: a copy of a vector into memory the kernel is asked (Linux
//! `madvise(MADV_HUGEPAGE)`, before the first touch) to back with 2 MiB pages. Rays
//! that wander the scene touch nodes and leaf blocks all over tens of megabytes; with
//! 4 KiB pages nearly every such access also misses the TLB. A hint only: where it is
//! not honoured the copy is an ordinary vector. It must not change any value.

/// A copy of `v` whose storage was advised for huge pages before it was written.
pub(super) fn huge_copy<T: Copy>(v: &[T]) -> Vec<T> {
    let mut out: Vec<T> = Vec::with_capacity(v.len());
    advise(out.as_mut_ptr().cast(), v.len() * std::mem::size_of::<T>());
    out.extend_from_slice(v);
    out
}

/// Asks for huge pages on the whole 2 MiB pages inside `[p, p + len)`.
#[cfg(target_os = "linux")]
fn advise(p: *mut u8, len: usize) {
    const HUGE: usize = 2 << 20;
    let start = (p as usize).next_multiple_of(HUGE);
    let end = (p as usize + len) / HUGE * HUGE;
    if end > start {
        // SAFETY: the range lies inside an allocation this function's caller owns;
        // MADV_HUGEPAGE changes how pages are backed, never their contents or mapping.
        unsafe {
            libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE);
        }
    }
}

#[cfg(not(target_os = "linux"))]
fn advise(_: *mut u8, _: usize) {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_copy_holds_the_same_values_small_or_large() {
        for n in [0usize, 3, 3 << 20] {
            let v: Vec<u64> = (0..n as u64).map(|i| i.wrapping_mul(0x9E37_79B9)).collect();
            assert_eq!(huge_copy(&v), v);
        }
    }
}
