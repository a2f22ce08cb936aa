//! The on-disk asset cache: one file per asset, named by its blake3 hex.
//!
//! Content-addressed, so a file is either the right bytes or garbage: every read is
//! re-hashed and a bad file is deleted. Writes go to a temporary name and are
//! renamed into place, so a crash never leaves a half-written asset under a real name.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use rayfarm_core::AssetId;

/// A directory of assets.
#[derive(Clone, Debug)]
pub struct AssetCache {
    dir: PathBuf,
}

impl AssetCache {
    /// Opens (creating) `dir`.
    pub fn open(dir: impl Into<PathBuf>) -> std::io::Result<Self> {
        let dir = dir.into();
        std::fs::create_dir_all(&dir)?;
        Ok(Self { dir })
    }

    /// Where the cache lives.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn path(&self, id: &AssetId) -> PathBuf {
        self.dir.join(id.to_hex())
    }

    /// The bytes of `id`, if cached and intact.
    pub fn get(&self, id: &AssetId) -> Option<Vec<u8>> {
        let path = self.path(id);
        let bytes = std::fs::read(&path).ok()?;
        if AssetId::of(&bytes) != *id {
            tracing::warn!(path = %path.display(), "corrupt cache entry removed");
            let _ = std::fs::remove_file(&path);
            return None;
        }
        Some(bytes)
    }

    /// Stores `bytes` under `id` (the caller has checked the hash).
    pub fn put(&self, id: &AssetId, bytes: &[u8]) -> std::io::Result<()> {
        // Unique to this write: workers of one process (or one host's several
        // processes) sharing a directory may store the same asset at once.
        static WRITES: AtomicU64 = AtomicU64::new(0);
        let n = WRITES.fetch_add(1, Ordering::Relaxed);
        let tmp = self
            .dir
            .join(format!(".{}.{}.{n}.tmp", id.to_hex(), std::process::id()));
        std::fs::write(&tmp, bytes)?;
        std::fs::rename(&tmp, self.path(id))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn put_then_get_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let cache = AssetCache::open(dir.path()).unwrap();
        let id = AssetId::of(b"mesh");
        assert!(cache.get(&id).is_none());
        cache.put(&id, b"mesh").unwrap();
        assert_eq!(cache.get(&id).as_deref(), Some(&b"mesh"[..]));
    }

    #[test]
    fn corrupt_entry_is_dropped_not_served() {
        let dir = tempfile::tempdir().unwrap();
        let cache = AssetCache::open(dir.path()).unwrap();
        let id = AssetId::of(b"mesh");
        std::fs::write(dir.path().join(id.to_hex()), b"tampered").unwrap();
        assert!(cache.get(&id).is_none());
        assert!(!dir.path().join(id.to_hex()).exists());
    }
}
