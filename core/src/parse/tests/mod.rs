//! Scene-level tests of the loader: the Bitterli scenes, fixtures in
//! `core/testdata/parse/`, and small inline scenes.

mod bitterli;
mod bounds;
mod bundle;
mod files;
mod fuzzed;
mod meshes;
mod options;
mod procedural;
mod shape_kinds;
mod surface;
mod syntax;
mod textures;

use std::path::{Path, PathBuf};

use glam::{Mat4, Vec3};

use super::*;
use crate::description::{
    ConductorSpec, FilterKind, LightDesc, MaterialDesc, MeshData, RgbTexture, SamplerKind,
    ShapeKind, TextureDesc,
};

fn testdata(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("testdata/parse")
        .join(name)
}

fn bitterli(scene: &str) -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/scenes/bitterli")
        .join(scene)
        .join("scene-v4.pbrt");
    if p.exists() {
        Some(p)
    } else {
        eprintln!("note: {} is absent; skipping", p.display());
        None
    }
}

fn parse(src: &str) -> Parsed {
    parse_pbrt_str(src, Path::new("inline.pbrt")).unwrap_or_else(|e| panic!("{e}"))
}

fn parse_err(src: &str) -> ParseError {
    parse_pbrt_str(src, Path::new("inline.pbrt")).expect_err("should fail")
}

fn mesh(parsed: &Parsed, shape: usize) -> MeshData {
    let ShapeKind::Mesh { asset } = parsed.description.shapes[shape].kind else {
        panic!("shape {shape} is not a mesh");
    };
    MeshData::decode(parsed.assets.get(&asset).expect("asset held")).unwrap()
}

fn origin_of(parsed: &Parsed, shape: usize) -> Vec3 {
    parsed.description.shapes[shape]
        .world_from_object
        .transform_point3(Vec3::ZERO)
}

fn has_warning(parsed: &Parsed, needle: &str) -> bool {
    parsed.warnings.iter().any(|w| w.contains(needle))
}
