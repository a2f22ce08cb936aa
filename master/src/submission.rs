//! Building a [`Submission`] from a scene file: parse (the client has the files),
//! apply command-line overrides, and pack the assets the description lists.
//!
//! Runs on the client, never on the master: the master only validates what arrives.
//! The scene is read as a bundle ([`rayfarm_core::parse::load_bundle`]): it may name
//! only files inside its own directory.

use std::path::Path;

use rayfarm_protocol::{Split, Submission};

/// Why a scene could not be made into a submission. Displays `file:line:column` for
/// parse errors.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// The parser refused the scene.
    #[error(transparent)]
    Parse(#[from] rayfarm_core::parse::ParseError),
    /// An override could not be applied.
    #[error("{file}: {message}")]
    Override {
        /// The scene file.
        file: String,
        /// What the override said.
        message: String,
    },
}

/// Loads `scene` with `overrides`; returns the submission and the parser's warnings.
pub fn load_with_warnings(
    scene: &Path,
    overrides: &rayfarm_core::render::Overrides,
    split: Split,
    buckets: u32,
    priority: i32,
) -> Result<(Submission, Vec<String>), LoadError> {
    let parsed = rayfarm_core::parse::load_bundle(scene)?;
    let mut warnings = parsed.warnings;
    let mut description = parsed.description;
    warnings.extend(
        overrides
            .apply(&mut description)
            .map_err(|message| LoadError::Override {
                file: scene.display().to_string(),
                message,
            })?,
    );
    let assets = description
        .assets
        .iter()
        .filter_map(|id| parsed.assets.get(id).map(|b| (*id, b.to_vec())))
        .collect();
    let name = job_name(scene);
    Ok((
        Submission {
            name,
            description,
            assets,
            priority,
            split,
            buckets,
            target_error: None,
        },
        warnings,
    ))
}

/// A job's name from its scene file: the file's stem under its directory's name
/// (`cornell-box/scene-v4` for `scenes/cornell-box/scene-v4.pbrt`), since a directory per
/// scene or shot, each holding a `scene.pbrt`, is the usual layout; the stem alone for
/// a file with no named directory. `rayfarm submit --name` gives one instead.
pub fn job_name(scene: &Path) -> String {
    let Some(stem) = scene.file_stem() else {
        return scene.display().to_string();
    };
    let stem = stem.to_string_lossy();
    let dir = std::path::absolute(scene)
        .ok()
        .and_then(|p| Some(p.parent()?.file_name()?.to_string_lossy().into_owned()));
    match dir {
        Some(dir) => format!("{dir}/{stem}"),
        None => stem.into_owned(),
    }
}

/// [`load_with_warnings`] without the warnings.
pub fn load(
    scene: &Path,
    spp: Option<u32>,
    resolution: Option<(u32, u32)>,
    split: Split,
    buckets: u32,
    priority: i32,
) -> Result<Submission, LoadError> {
    let overrides = rayfarm_core::render::Overrides {
        spp,
        resolution,
        ..Default::default()
    };
    load_with_warnings(scene, &overrides, split, buckets, priority).map(|(s, _)| s)
}

/// Makes `sub` an adaptive job: each tile sampled until its estimated relative error
/// at 95% confidence is at most `target_error`, and at most `max_spp` samples per
/// pixel (default [`rayfarm_core::adaptive::DEFAULT_MAX_SPP`]), which becomes the
/// description's samples per pixel: the sampler's nominal count, so that a pixel's
/// sample `i` is the same whichever pass draws it. The master validates both.
pub fn make_adaptive(sub: &mut Submission, target_error: f64, max_spp: Option<u32>) {
    sub.target_error = Some(target_error);
    sub.description.sampler.samples_per_pixel =
        max_spp.unwrap_or(rayfarm_core::adaptive::DEFAULT_MAX_SPP);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_job_is_named_by_its_directory_and_stem() {
        let name = |p: &str| job_name(Path::new(p));
        assert_eq!(
            name("scenes/cornell-box/scene-v4.pbrt"),
            "cornell-box/scene-v4"
        );
        assert_eq!(name("/shots/sh010/frame.0042.pbrt"), "sh010/frame.0042");
        assert_eq!(name("/box.pbrt"), "box");
        // Relative to where the client runs: that directory's name.
        let here = std::env::current_dir().unwrap();
        let dir = here.file_name().unwrap().to_string_lossy();
        assert_eq!(name("box.pbrt"), format!("{dir}/box"));
    }
}
