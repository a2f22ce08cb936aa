//! Files and directories only their owner may read: the master's data dir and a worker's
//! cache, whose contents (keys, scenes, images) are nobody else's business.
//!
//! Files are created with mode 0600 and directories with 0700 from the start (never
//! created open and closed after), so there is no moment when another user could open
//! them. This module owns those modes and the test of whether a path is shared with
//! group or others; it decides nothing about what to do with a shared one (the callers
//! warn, fix or refuse). Off Unix the modes do not exist and every function is the
//! plain one.

use std::fs::{File, OpenOptions};
use std::io::Write as _;
use std::path::Path;

/// Options that create a file only its owner may read or write (0600); set the access
/// (`write`, `append`, `create`…) as with [`OpenOptions::new`].
pub fn options() -> OpenOptions {
    #[allow(unused_mut)]
    let mut options = OpenOptions::new();
    #[cfg(unix)]
    std::os::unix::fs::OpenOptionsExt::mode(&mut options, 0o600);
    options
}

/// Creates (or truncates) `path` for writing, mode 0600 when new: [`File::create`]'s
/// private twin.
pub fn create(path: &Path) -> std::io::Result<File> {
    options().write(true).create(true).truncate(true).open(path)
}

/// Writes `bytes` to `path` as [`std::fs::write`] does, mode 0600 when new.
pub fn write(path: &Path, bytes: impl AsRef<[u8]>) -> std::io::Result<()> {
    create(path)?.write_all(bytes.as_ref())
}

/// Creates `path` and its missing parents, each new one mode 0700.
pub fn create_dir_all(path: &Path) -> std::io::Result<()> {
    let mut builder = std::fs::DirBuilder::new();
    builder.recursive(true);
    #[cfg(unix)]
    std::os::unix::fs::DirBuilderExt::mode(&mut builder, 0o700);
    builder.create(path)
}

/// The permission bits of `path` (following links) when group or others have any,
/// as ssh judges a private key: `Some(0o644)` for a file anyone may read.
pub fn shared_mode(path: &Path) -> std::io::Result<Option<u32>> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt as _;
        let mode = std::fs::metadata(path)?.permissions().mode() & 0o777;
        Ok((mode & 0o077 != 0).then_some(mode))
    }
    #[cfg(not(unix))]
    {
        std::fs::metadata(path).map(|_| None)
    }
}

/// Takes every permission of group and others away from `path` (a data dir or key file
/// made by an older rayfarm, or by hand); returns the mode it had when that changed it.
pub fn restrict(path: &Path) -> std::io::Result<Option<u32>> {
    let Some(mode) = shared_mode(path)? else {
        return Ok(None);
    };
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt as _;
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode & 0o700))?;
    }
    Ok(Some(mode))
}

/// Whether the current process's user owns `path`: ssh refuses only its own user's key
/// files that others may read, since a file of another owner (root's credential handed
/// over by systemd, with an ACL) is that owner's to guard.
pub fn owned_by_us(path: &Path) -> std::io::Result<bool> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt as _;
        // SAFETY: geteuid has no preconditions and cannot fail.
        let euid = unsafe { libc::geteuid() };
        Ok(std::fs::metadata(path)?.uid() == euid)
    }
    #[cfg(not(unix))]
    {
        std::fs::metadata(path).map(|_| true)
    }
}

#[cfg(all(test, unix))]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt as _;

    fn mode(path: &Path) -> u32 {
        std::fs::metadata(path).unwrap().permissions().mode() & 0o777
    }

    #[test]
    fn new_files_and_directories_are_the_owners_alone() {
        let dir = tempfile::tempdir().unwrap();
        let nested = dir.path().join("a/b");
        create_dir_all(&nested).unwrap();
        assert_eq!(mode(&dir.path().join("a")), 0o700);
        assert_eq!(mode(&nested), 0o700);
        let file = nested.join("f");
        write(&file, b"secret").unwrap();
        assert_eq!(mode(&file), 0o600);
        assert_eq!(std::fs::read(&file).unwrap(), b"secret");
        assert_eq!(shared_mode(&file).unwrap(), None);
    }

    #[test]
    fn restrict_takes_group_and_others_away_and_says_from_what() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("k");
        std::fs::write(&file, b"k").unwrap();
        std::fs::set_permissions(&file, std::fs::Permissions::from_mode(0o664)).unwrap();
        assert_eq!(shared_mode(&file).unwrap(), Some(0o664));
        assert_eq!(restrict(&file).unwrap(), Some(0o664));
        assert_eq!(mode(&file), 0o600);
        assert_eq!(restrict(&file).unwrap(), None, "nothing left to take");
        assert!(owned_by_us(&file).unwrap());
    }
}
