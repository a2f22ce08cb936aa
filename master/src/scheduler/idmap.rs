//! Hash maps keyed by the master's own ids (workers, leases).
//!
//! The scheduler looks a worker's rate and slot up several times per decision; on a
//! thousand workers a B-tree's ten comparisons per lookup were a visible share of its
//! time. Ids are small integers the master hands out itself, never chosen by a peer, so
//! one multiply spreads them well enough and no keyed (DoS-resistant) hash is needed.
//! Iteration order is fixed for a given insertion history, but callers that need an
//! order (anything summed in floating point, any tie-break) must not iterate these.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// A `HashMap` for id keys. See the module docs.
pub(crate) type IdMap<K, V> = HashMap<K, V, BuildHasherDefault<IdHasher>>;

/// Fibonacci hashing of one integer id.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct IdHasher(u64);

impl Hasher for IdHasher {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        // Ids hash through `write_u64`; anything else still hashes, just slower.
        for &b in bytes {
            self.write_u64(u64::from(b) ^ self.0.rotate_left(8));
        }
    }

    fn write_u64(&mut self, n: u64) {
        self.0 = (self.0 ^ n).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayfarm_protocol::WorkerId;

    #[test]
    fn sequential_ids_spread_over_buckets() {
        let mut m: IdMap<WorkerId, u32> = IdMap::default();
        for i in 0..10_000 {
            m.insert(WorkerId(i), i as u32);
        }
        assert_eq!(m.len(), 10_000);
        assert!((0..10_000).all(|i| m[&WorkerId(i)] == i as u32));
        // Low bits of the hash (hashbrown's bucket index) take every value for
        // consecutive ids, so no bucket collects a run of them.
        let mut seen = [false; 256];
        for i in 0..256u64 {
            let mut h = IdHasher::default();
            h.write_u64(i);
            seen[(h.finish() >> 56) as usize] = true;
        }
        assert!(seen.iter().filter(|s| **s).count() > 150);
    }
}
