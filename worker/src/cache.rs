//! The on-disk asset cache: one file per asset, named by its blake3 hex.
//!
//! Content-addressed, so a file is either the right bytes or garbage: every read is
//! re-hashed and a bad file is deleted. Writes go to a temporary name and are
//! renamed into place, so a crash never leaves a half-written asset under a real name.
//! The directory is 0700 and its files 0600: a scene's assets are its owner's.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use rayfarm_core::AssetId;
use rayfarm_protocol::private;

/// A directory of assets.
#[derive(Clone, Debug)]
pub struct AssetCache {
    dir: PathBuf,
}

impl AssetCache {
    /// Opens (creating) `dir`, taking group's and others' access away from one made
    /// before (with a warning).
    pub fn open(dir: impl Into<PathBuf>) -> std::io::Result<Self> {
        let dir = dir.into();
        private::create_dir_all(&dir)?;
        if let Some(mode) = private::restrict(&dir)? {
            tracing::warn!(
                cache = %dir.display(),
                "the cache dir had mode {mode:04o}, which let others on this machine in: made \
                 it 0700"
            );
        }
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
        private::write(&tmp, bytes)?;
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

    #[cfg(unix)]
    #[test]
    fn the_cache_is_the_owners_alone_even_when_it_was_not() {
        use std::os::unix::fs::PermissionsExt as _;
        let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        let dir = tempfile::tempdir().unwrap();
        let old = dir.path().join("old");
        std::fs::create_dir(&old).unwrap();
        std::fs::set_permissions(&old, std::fs::Permissions::from_mode(0o755)).unwrap();
        let cache = AssetCache::open(&old).unwrap();
        assert_eq!(mode(&old), 0o700);
        let id = AssetId::of(b"mesh");
        cache.put(&id, b"mesh").unwrap();
        assert_eq!(mode(&old.join(id.to_hex())), 0o600);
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
