//! Scene loading: pbrt-v4 files (and OBJ models) → [`SceneDescription`] + assets.
//!
//! The parser knows nothing of BVHs or renderable scenes: it tokenises, tracks pbrt's
//! graphics state (transforms, materials, attributes, named objects), reads external
//! meshes (PLY, OBJ) into content-addressed [`MeshData`] assets and texture images into
//! [`crate::texture::ImageFile`] ones, and applies pbrt-v4's defaults. Every error names file:line:column; every feature it does not implement is
//! reported as a warning or an error, never dropped silently.
//!
//! # Layout
//! - `lexer`: tokens with file:line:column; `args`: positional directive arguments.
//! - `params`: typed parameter lists; unused parameters become warnings.
//! - `state`: graphics state, CTM stack, named coordinate systems/materials/textures.
//! - `directives`: the builder and its dispatch on directive names, `Include`, instancing.
//! - `options`: camera, film, sampler, filter, integrator (defaults and substitutions).
//! - `materials`: materials, spectrum parameters; `spectrum`: spectra → RGB.
//! - `textures`: the `Texture` directive, image files read once each.
//! - `shapes`: shapes and lights; `ply`, `obj`: mesh files.
//!
//! Relative file names (`Include`, `plymesh`, `objmesh`, `imagemap`) resolve against
//! the directory of the top-level file, as in pbrt-v4. A scene loaded to be submitted
//! ([`load_bundle`]) may name only files inside that directory: absolute names, `..`
//! that climb out and links that lead out are errors naming file and line, so that a
//! scene from elsewhere cannot make a client send `/etc/passwd` as a mesh.

mod args;
mod directives;
mod gz;
mod lexer;
mod materials;
mod media;
mod media_kinds;
mod obj;
mod options;
mod params;
mod ply;
mod procedural;
mod shape_kinds;
mod shapes;
mod spectra;
mod spectrum;
mod state;
mod surface;
mod textures;

use std::path::{Path, PathBuf};

use crate::description::{AssetStore, SceneDescription};

/// A loaded scene: the description, the assets it references, and what was not honoured.
#[derive(Clone, Debug)]
pub struct Parsed {
    /// The scene as data.
    pub description: SceneDescription,
    /// Every asset the description references, by content hash.
    pub assets: AssetStore,
    /// Substitutions and ignored features, each naming file:line:column.
    pub warnings: Vec<String>,
}

/// A scene that could not be loaded.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{}:{line}:{column}: {message}", file.display())]
pub struct ParseError {
    /// The file in which the problem lies.
    pub file: PathBuf,
    /// 1-based line.
    pub line: u32,
    /// 1-based column.
    pub column: u32,
    /// What was expected, or what is wrong.
    pub message: String,
}

/// A scene file's extension, lower case, with `.pbrt.gz` read as `pbrt`.
fn scene_extension(path: &Path) -> Option<String> {
    let plain = if gz::is_gzip(path) {
        Path::new(path.file_stem()?)
    } else {
        path
    };
    plain
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .filter(|e| e == "pbrt" || !gz::is_gzip(path))
}

/// Reads a top-level scene file (decompressed when its name ends in `.gz`).
fn read_scene(path: &Path) -> Result<String, ParseError> {
    gz::read_text(path, crate::bounds::MAX_GUNZIPPED_BYTES)
        .map_err(|e| whole_file_error(path, format!("cannot read the scene: {e}")))
}

/// Loads a scene by extension: `.pbrt` (or `.pbrt.gz`) as pbrt-v4, `.obj` as a model
/// with a framing camera.
pub fn load(path: &Path) -> Result<Parsed, ParseError> {
    match scene_extension(path).as_deref() {
        Some("pbrt") => parse_pbrt_file(path),
        Some("obj") => load_obj_model(path),
        _ => Err(whole_file_error(
            path,
            "expected a .pbrt (or .pbrt.gz) scene or an .obj model",
        )),
    }
}

/// Like [`load`], for a scene that is submitted as a bundle: every file it names
/// (`Include`, `Import`, `plymesh`, `objmesh`, spectrum files, `imagemap` files, an OBJ's
/// MTL and its `map_Kd` images) must lie inside the top-level file's directory.
pub fn load_bundle(path: &Path) -> Result<Parsed, ParseError> {
    match scene_extension(path).as_deref() {
        Some("pbrt") => {
            let src = read_scene(path)?;
            parse_pbrt(&src, path, true)
        }
        Some("obj") => obj::load_obj_model(path, true),
        _ => Err(whole_file_error(
            path,
            "expected a .pbrt (or .pbrt.gz) scene or an .obj model",
        )),
    }
}

/// Parses the pbrt-v4 scene file at `path` (and everything it includes).
pub fn parse_pbrt_file(path: &Path) -> Result<Parsed, ParseError> {
    let src = read_scene(path)?;
    parse_pbrt_str(&src, path)
}

/// Parses pbrt-v4 source `src` as if read from `file`: locations name `file`, and
/// relative file names resolve against its directory.
pub fn parse_pbrt_str(src: &str, file: &Path) -> Result<Parsed, ParseError> {
    parse_pbrt(src, file, false)
}

/// [`parse_pbrt_str`], confined to `file`'s directory when `confine`.
fn parse_pbrt(src: &str, file: &Path, confine: bool) -> Result<Parsed, ParseError> {
    let base = file.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut builder = directives::Builder::new(base.clone());
    if confine {
        builder.confine = Some(if base.as_os_str().is_empty() {
            PathBuf::from(".")
        } else {
            base
        });
    }
    builder.parse_source(src, file)?;
    if !builder.in_world {
        return Err(no_world(src, file));
    }
    builder.finish(file)
}

/// Why a file that was read to its end without `WorldBegin` is refused: it is empty
/// (nothing but blanks and comments: pbrt's defaults would render a black 1280×720
/// frame), or it never began the world (a file cut short, or an `Include`d part given
/// as the scene). Named at line 1, or at the file's last line.
fn no_world(src: &str, file: &Path) -> ParseError {
    let empty = matches!(lexer::Lexer::new(src, file.into()).next_token(), Ok(None));
    let (line, message) = if empty {
        (
            1,
            "the scene is empty: a pbrt-v4 scene needs WorldBegin and something to render",
        )
    } else {
        (
            src.lines().count().max(1) as u32,
            "the scene ends without WorldBegin (a file cut short, or a part of a scene meant to be included?)",
        )
    };
    ParseError {
        file: file.to_path_buf(),
        line,
        column: 1,
        message: message.into(),
    }
}

/// Loads an OBJ model (materials from its MTL) as a scene: a camera framing it, an
/// 800×600 film, Sobol' 64 spp, a Gaussian filter, path tracing to depth 8, and a uniform
/// environment light when the model has no emitters.
pub fn load_obj_model(path: &Path) -> Result<Parsed, ParseError> {
    obj::load_obj_model(path, false)
}

/// Entry points for the fuzz targets (`fuzz/`) and their regression tests: each parser
/// fed bytes from memory. Not an API to build on.
#[doc(hidden)]
pub mod fuzzing {
    use std::path::Path;

    use super::{ParseError, Parsed};
    use crate::MeshData;

    /// A PLY file's bytes → its mesh.
    pub fn ply(bytes: &[u8]) -> Result<MeshData, String> {
        super::ply::parse_ply(bytes)
    }

    /// An OBJ file's bytes → its merged mesh (MTL files are not read).
    pub fn obj(bytes: &[u8]) -> Result<MeshData, String> {
        super::obj::obj_mesh(&mut std::io::BufReader::new(bytes))
    }

    /// An image file's bytes, after one byte that picks its format (PNG, JPEG, EXR,
    /// PFM, TGA, HDR, QOI, BMP by its value mod 8) → its texels, as a worker decodes a texture it is sent,
    /// once the master's row-by-row verification has run on it.
    pub fn image(data: &[u8]) -> Result<crate::texture::ImageData, String> {
        use crate::texture::{ImageFile, ImageFormat};
        let (&pick, bytes) = data.split_first().ok_or("empty")?;
        let format = [
            ImageFormat::Png,
            ImageFormat::Jpeg,
            ImageFormat::Exr,
            ImageFormat::Pfm,
            ImageFormat::Tga,
            ImageFormat::Hdr,
            ImageFormat::Qoi,
            ImageFormat::Bmp,
        ][pick as usize % 8];
        let file = ImageFile {
            format,
            bytes: bytes.to_vec(),
        };
        let _ = file.verify();
        file.decode().map(|d| d.data)
    }

    /// pbrt-v4 source → a scene, as a bundle in a directory that does not exist, so
    /// that whatever it names, nothing is read from the disk.
    pub fn pbrt(src: &str) -> Result<Parsed, ParseError> {
        super::parse_pbrt(src, Path::new("/nonexistent-rayfarm-fuzz/scene.pbrt"), true)
    }
}

/// An error about a file as a whole (it cannot be read, or has the wrong kind).
fn whole_file_error(path: &Path, message: impl Into<String>) -> ParseError {
    ParseError {
        file: path.to_path_buf(),
        line: 1,
        column: 1,
        message: message.into(),
    }
}

#[cfg(test)]
mod tests;
