//! Reading the files a scene names, gzip-compressed or not: a name ending in `.gz`
//! (`scene.pbrt.gz`, `mesh.ply.gz`, as pbrt-v4 decides) is decompressed as it is read.
//!
//! What a compressed file may decompress to is bounded ([`crate::bounds::MAX_GUNZIPPED_BYTES`],
//! lowered by tests): a few kilobytes of gzip can stand for gigabytes, so the stream is
//! read at most one byte past the bound, and a file past it is an error, never an
//! allocation of what it claims. It must not know what the bytes mean.

use std::io::Read;
use std::path::Path;

/// Whether `path` names a gzip-compressed file (its name ends in `.gz`, any case).
pub(crate) fn is_gzip(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("gz"))
}

/// The bytes of the file at `path`, decompressed when it is gzip, to at most `limit`.
/// The error says why, without the path (the caller names the file).
pub(crate) fn read(path: &Path, limit: u64) -> Result<Vec<u8>, String> {
    if !is_gzip(path) {
        return std::fs::read(path).map_err(|e| e.to_string());
    }
    let file = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    flate2::read::MultiGzDecoder::new(std::io::BufReader::new(file))
        .take(limit.saturating_add(1))
        .read_to_end(&mut out)
        .map_err(|e| format!("not a valid gzip file: {e}"))?;
    if out.len() as u64 > limit {
        return Err(format!(
            "it decompresses to more than {} MiB, the most a compressed file may hold",
            limit >> 20
        ));
    }
    Ok(out)
}

/// [`read`], as UTF-8 text (a scene file).
pub(crate) fn read_text(path: &Path, limit: u64) -> Result<String, String> {
    let bytes = read(path, limit)?;
    String::from_utf8(bytes).map_err(|e| {
        format!(
            "not UTF-8 text (byte {} is not){}",
            e.utf8_error().valid_up_to(),
            if is_gzip(path) {
                ""
            } else {
                "; a compressed file's name must end in .gz"
            }
        )
    })
}
