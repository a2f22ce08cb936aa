//! Backing the BVH's big arrays with huge pages where the OS offers them.
//!
//! Owns [`HugeArray`]: a fixed-length array whose storage, when it spans at least one
//! 2 MiB page, is 2 MiB-aligned, rounded up to whole 2 MiB pages and advised for huge
//! pages (Linux `madvise(MADV_HUGEPAGE)`) before its first touch. Rays that wander the
//! scene touch nodes and leaf blocks all over tens of megabytes; with 4 KiB pages nearly
//! every such access also misses the TLB. The advice is a hint only: where it is not
//! honoured the array is ordinary memory. It must not change any value.

use std::alloc::{Layout, alloc, dealloc, handle_alloc_error};
use std::ptr::NonNull;

/// A huge page.
const HUGE: usize = 2 << 20;

/// An immutable array of `Copy` values in (hinted) huge pages.
pub(super) struct HugeArray<T: Copy> {
    /// `len` initialised values; dangling when nothing is allocated.
    ptr: NonNull<T>,
    /// Values.
    len: usize,
    /// What was allocated, or `None` for nothing (no values, or zero-sized ones).
    layout: Option<Layout>,
}

// SAFETY: a `HugeArray` owns its values exclusively, like a `Box<[T]>`.
unsafe impl<T: Copy + Send> Send for HugeArray<T> {}
// SAFETY: shared access only reads, like `&[T]`.
unsafe impl<T: Copy + Sync> Sync for HugeArray<T> {}

impl<T: Copy> HugeArray<T> {
    /// A copy of `v`.
    pub(super) fn new(v: &[T]) -> Self {
        let bytes = std::mem::size_of_val(v);
        if bytes == 0 {
            return Self {
                ptr: NonNull::dangling(),
                len: v.len(),
                layout: None,
            };
        }
        let layout = if bytes >= HUGE {
            Layout::from_size_align(bytes.next_multiple_of(HUGE), HUGE)
        } else {
            Layout::array::<T>(v.len())
        }
        .expect("an array that already exists in memory has a valid layout");
        // SAFETY: the layout has non-zero size.
        let raw = unsafe { alloc(layout) };
        let Some(ptr) = NonNull::new(raw.cast::<T>()) else {
            handle_alloc_error(layout)
        };
        if bytes >= HUGE {
            advise(raw, layout.size());
        }
        // SAFETY: `ptr` is a fresh allocation of at least `len` values of `T`, aligned
        // for `T` (2 MiB or T's own alignment), disjoint from `v`.
        unsafe { std::ptr::copy_nonoverlapping(v.as_ptr(), ptr.as_ptr(), v.len()) };
        Self {
            ptr,
            len: v.len(),
            layout: Some(layout),
        }
    }
}

impl<T: Copy> std::ops::Deref for HugeArray<T> {
    type Target = [T];

    #[inline(always)]
    fn deref(&self) -> &[T] {
        // SAFETY: `ptr` holds `len` initialised values (or is dangling with len 0 or a
        // zero-sized T), alive as long as `self`.
        unsafe { std::slice::from_raw_parts(self.ptr.as_ptr(), self.len) }
    }
}

impl<T: Copy> Drop for HugeArray<T> {
    fn drop(&mut self) {
        if let Some(layout) = self.layout {
            // SAFETY: allocated in `new` with exactly this layout; `T: Copy` needs no drop.
            unsafe { dealloc(self.ptr.as_ptr().cast(), layout) };
        }
    }
}

impl<T: Copy> Clone for HugeArray<T> {
    fn clone(&self) -> Self {
        Self::new(self)
    }
}

impl<T: Copy> std::fmt::Debug for HugeArray<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "HugeArray({} × {} bytes)",
            self.len,
            std::mem::size_of::<T>()
        )
    }
}

/// Asks for huge pages on `[p, p + len)`, 2 MiB-aligned and untouched.
#[cfg(target_os = "linux")]
fn advise(p: *mut u8, len: usize) {
    // SAFETY: the range is an allocation of the caller's; MADV_HUGEPAGE changes how
    // pages are backed, never their contents or mapping.
    unsafe {
        libc::madvise(p.cast(), len, libc::MADV_HUGEPAGE);
    }
}

#[cfg(not(target_os = "linux"))]
fn advise(_: *mut u8, _: usize) {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_array_holds_the_same_values_empty_small_or_large_and_clones() {
        for n in [0usize, 3, 3 << 20] {
            let v: Vec<u64> = (0..n as u64).map(|i| i.wrapping_mul(0x9E37_79B9)).collect();
            let h = HugeArray::new(&v);
            assert_eq!(&h[..], &v[..]);
            assert_eq!(&h.clone()[..], &v[..]);
            if n >= HUGE / 8 {
                assert_eq!(h.as_ptr() as usize % HUGE, 0, "2 MiB-aligned");
            }
        }
        let units = HugeArray::new(&[(); 5]);
        assert_eq!(units.len(), 5);
    }
}
