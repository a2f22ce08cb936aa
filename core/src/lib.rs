//! rayfarm-core: the renderer.
//!
//! # Layout
//! - [`parse`]: pbrt-v4 (and OBJ) files → [`SceneDescription`] + [`AssetStore`]. No BVH here.
//! - [`description`]: the scene as serialisable data; what travels to workers.
//! - [`scene`]: [`Scene::build`] turns a description into something renderable.
//! - [`bounds`]: the bounds on every scene parameter that sizes an allocation or a loop.
//! - [`geometry`]: rays, shapes, watertight triangles, the BVH, robust ray spawning.
//! - [`film`]: [`Bucket`] (pixel rect × sample range), [`PixelBlock`], exact [`Film::merge`].
//! - [`render`]: [`render_bucket`], the pure function from (scene, bucket) to a block.
//! - [`sampler`], [`filter`], [`camera`], [`bsdf`], [`material`], [`texture`], [`light`], [`integrator`]: the
//!   pieces of a path sample, each a pure function of its inputs.
//! - [`spectrum`]: spectral rendering's pieces as pbrt-v4 has them: wavelengths, CIE data, colour
//!   spaces, RGB → spectrum, named spectra, the sensor.
//! - [`photon`]: photon mapping (`sppm` as progressive photon mapping, `photonmap` as
//!   Jensen's final gather): photons, their maps, the camera-side estimators.
//! - [`image`]: EXR (RGBA + variance, spp, time layers) and PNG preview output, EXR input.
//! - [`metrics`]: error of an image against a reference (relMSE, RMSE, bias), as bench/metrics.py.
//! - [`estimate`]: error of an image estimated from its own per-pixel variance (no reference).
//! - [`adaptive`]: adaptive sampling's plan: which tiles get more samples after each pass.
//! - [`reference`]: where the reference images we compare against depart from their scene files.
//! - [`cputime`]: CPU seconds of this thread or process (benchmarks, the simulator).
//! - [`raybench`]: the ray-throughput benchmark's file formats and runner.

#![warn(missing_docs, unreachable_pub)]

pub mod adaptive;
pub mod bounds;
pub mod bsdf;
pub mod camera;
pub mod cputime;
pub mod description;
pub mod differentials;
pub mod estimate;
pub mod film;
pub mod filter;
pub mod geometry;
pub mod image;
pub mod integrator;
pub mod light;
pub mod material;
pub mod metrics;
pub mod parse;
pub mod photon;
pub mod raybench;
pub mod reference;
pub mod render;
pub mod sampler;
pub mod scene;
pub mod spectrum;
pub mod surface;
pub mod texture;
pub mod volume;

pub use description::{AssetId, AssetStore, MeshData, SceneDescription};
pub use film::{
    Bucket, Film, FilmError, FilmRead, PixelBlock, PixelSums, Rect, SampleRange, TileFilm, TileGrid,
};
pub use scene::{BuildError, Scene};
