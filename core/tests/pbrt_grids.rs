//! Heterogeneous media against pbrt-v4 itself (`Integrator "volpath"`): an `rgbgrid`
//! (RGB coefficient and emission grids, `scale`, `Lescale`), pbrt-v4's procedural
//! `cloud`, a `nanovdb` file written by `tests/data/pbrt_v4/nanovdb_writer.py` (density
//! and a temperature grid glowing as a blackbody) and a `uniformgrid` with `temperature`
//! and `Lescale` grids. Each `NAME.exr` beside its `NAME.pbrt` in `tests/data/pbrt_v4/`
//! is pbrt-v4's render (README there, "Heterogeneous media"); rayfarm in its default
//! mode for a pbrt-v4 file (spectral) must agree within noise. Then the majorant grid:
//! the same image as one majorant for the whole box.

mod pbrt_support;

use rayfarm_core::render::{Overrides, render_film};
use rayfarm_core::{Bucket, SampleRange, Scene};

fn agrees(name: &str, spp: u32, pbrt_spp: u32) {
    let r = pbrt_support::reported(
        name,
        spp,
        pbrt_spp,
        None,
        &["RGB transport uses an approximate"],
    );
    assert!(r.max_bias() < 0.02, "{name}: mean off by {:+.4?}", r.bias);
    assert!(r.mean_z2 < 1.3, "{name}: mean z² {}", r.mean_z2);
    assert!(r.outliers < 0.01, "{name}: {} beyond 4σ", r.outliers);
}

#[test]
fn an_rgb_grid_with_emission_matches_pbrt() {
    agrees("medium_rgbgrid", 256, 4096);
}

/// RGB transport too: an RGB grid's coefficients and emission as given (its emission
/// times the illuminant's luminance, as pbrt-v4's spectral emission has it).
#[test]
fn an_rgb_grid_matches_pbrt_in_rgb_transport() {
    let r = pbrt_support::reported(
        "medium_rgbgrid",
        256,
        4096,
        Some(rayfarm_core::description::ColourMode::Rgb),
        &[],
    );
    assert!(r.max_bias() < 0.03, "mean off by {:+.4?}", r.bias);
}

#[test]
fn the_procedural_cloud_matches_pbrt() {
    agrees("medium_cloud", 128, 2048);
}

#[test]
fn a_nanovdb_file_written_here_matches_pbrt() {
    agrees("medium_nanovdb", 256, 4096);
}

#[test]
fn a_grid_glowing_by_temperature_matches_pbrt() {
    agrees("medium_gridtemp", 256, 4096);
}

/// Each comparison fails with its feature taken out of the scene rayfarm renders:
/// `rgbgrid` without its `Le` grid, the temperature grid's emission gone (its name
/// changed on the `nanovdb` medium, its values zeroed on the `uniformgrid`), the cloud's
/// noise at another frequency (6, not 5), its `density` left at the default, or the
/// cloud gone.
#[test]
fn the_comparisons_fail_with_the_features_removed() {
    let read = |name: &str| {
        std::fs::read_to_string(pbrt_support::data_dir().join(format!("{name}.pbrt"))).unwrap()
    };
    let gridtemp = read("medium_gridtemp");
    let start = gridtemp.find("\"float temperature\" [").unwrap();
    let end = start + gridtemp[start..].find(']').unwrap() + 1;
    let cold: String = gridtemp[start..end]
        .split(' ')
        .map(|w| if w.parse::<f32>().is_ok() { "0" } else { w })
        .collect::<Vec<_>>()
        .join(" ");
    let rgb = read("medium_rgbgrid");
    let le = rgb.find("\"rgb Le\"").unwrap();
    let le_end = le + rgb[le..].find(']').unwrap() + 1;
    let cases = [
        (
            "medium_rgbgrid",
            format!("{}{}", &rgb[..le], &rgb[le_end..]),
            64,
        ),
        (
            "medium_nanovdb",
            read("medium_nanovdb").replace(
                "\"nanovdb\"",
                "\"nanovdb\" \"string temperaturename\" \"none\"",
            ),
            64,
        ),
        (
            "medium_gridtemp",
            format!("{}{cold}{}", &gridtemp[..start], &gridtemp[end..]),
            64,
        ),
        (
            "medium_cloud",
            read("medium_cloud").replace(
                "\"float density\"",
                "\"float frequency\" [ 6 ] \"float density\"",
            ),
            128,
        ),
        (
            "medium_cloud",
            read("medium_cloud").replace("\"float density\" [ 2 ]", ""),
            128,
        ),
        (
            "medium_cloud",
            read("medium_cloud").replace("MediumInterface \"c\" \"\"", ""),
            128,
        ),
    ];
    for (name, src, spp) in cases {
        let pbrt_spp = if name == "medium_cloud" { 2048 } else { 4096 };
        let r = pbrt_support::compare_src(name, &src, spp, pbrt_spp, None);
        eprintln!(
            "{name}, feature removed: bias {:+.4?} mean z² {:.2} outliers {:.4}",
            r.bias, r.mean_z2, r.outliers
        );
        assert!(
            r.max_bias() > 0.02 || r.mean_z2 > 1.3 || r.outliers > 0.01,
            "{name}: the check does not see the feature"
        );
    }
}

/// A thin blob of density in a big `uniformgrid` box: 24³ samples, all zero but a ball
/// of radius 3 samples.
fn sparse_scene() -> String {
    let n = 24i32;
    let mut d = String::new();
    for z in 0..n {
        for y in 0..n {
            for x in 0..n {
                let r2 = (x - 7).pow(2) + (y - 12).pow(2) + (z - 15).pow(2);
                let v = if r2 <= 9 { 8.0 - 0.7 * r2 as f32 } else { 0.0 };
                d += &format!("{v} ");
            }
        }
    }
    format!(
        "LookAt 0 1.4 -4.2  0 0.9 0  0 1 0\n\
         Camera \"perspective\" \"float fov\" [ 34 ]\n\
         Film \"rgb\" \"integer xresolution\" [ 24 ] \"integer yresolution\" [ 24 ]\n\
         Sampler \"zsobol\" \"integer pixelsamples\" [ 64 ]\n\
         Integrator \"volpath\" \"integer maxdepth\" [ 16 ]\n\
         WorldBegin\n\
         LightSource \"infinite\" \"rgb L\" [ 0.5 0.5 0.5 ]\n\
         AttributeBegin\n\
           MakeNamedMedium \"thin\" \"string type\" \"uniformgrid\" \"integer nx\" [ {n} ] \
             \"integer ny\" [ {n} ] \"integer nz\" [ {n} ] \"float density\" [ {d} ] \
             \"point3 p0\" [ -1.5 -0.6 -1.5 ] \"point3 p1\" [ 1.5 2.4 1.5 ] \
             \"rgb sigma_a\" [ 0.3 0.5 0.7 ] \"rgb sigma_s\" [ 1.5 1.2 1.0 ]\n\
         AttributeEnd\n\
         AttributeBegin\n\
           MediumInterface \"thin\" \"\"\n\
           Material \"interface\"\n\
           Translate 0 0.9 0\n\
           Shape \"sphere\" \"float radius\" [ 1.45 ]\n\
         AttributeEnd\n\
         AttributeBegin\n\
           Material \"diffuse\" \"rgb reflectance\" [ 0.5 0.5 0.5 ]\n\
           Shape \"trianglemesh\" \"point3 P\" [ -6 -0.7 -6  6 -0.7 -6  6 -0.7 6  -6 -0.7 6 ] \
             \"integer indices\" [ 0 1 2  0 2 3 ]\n\
         AttributeEnd\n"
    )
}

fn film_of(scene: &Scene) -> rayfarm_core::Film {
    let (w, h) = scene.resolution();
    render_film(
        scene,
        &Bucket::tiled(w, h, 8, SampleRange::all(scene.spp())),
        2,
        &|_| {},
    )
}

/// The majorant grid changes how many null collisions a path takes, never what it
/// estimates: on a sparse grid and on the NanoVDB file, the image with pbrt-v4's
/// majorant grid and with one majorant for the whole box agree within their noise.
#[test]
fn the_majorant_grid_gives_the_image_of_a_single_majorant() {
    let sparse = sparse_scene();
    let nanovdb = std::fs::read_to_string(pbrt_support::data_dir().join("medium_nanovdb.pbrt"))
        .expect("the nanovdb scene");
    for (what, src, spp) in [
        ("sparse uniformgrid", sparse, 256),
        ("nanovdb", nanovdb, 128),
    ] {
        let path = pbrt_support::data_dir().join("majorant_check.pbrt");
        let parsed =
            rayfarm_core::parse::parse_pbrt_str(&src, &path).unwrap_or_else(|e| panic!("{e}"));
        let mut desc = parsed.description.clone();
        Overrides {
            spp: Some(spp),
            ..Default::default()
        }
        .apply(&mut desc)
        .expect("overrides apply");
        let grid = Scene::build(&desc, &parsed.assets).expect("builds");
        let mut one = Scene::build(&desc, &parsed.assets).expect("builds");
        rayfarm_core::volume::single_majorants(&mut one);
        let (a, b) = (film_of(&grid), film_of(&one));
        let (mut z2, mut n) = (0.0f64, 0usize);
        let (mut ma, mut mb) = ([0.0f64; 3], [0.0f64; 3]);
        for (pa, pb) in a.pixels().iter().zip(b.pixels()) {
            let (va, vb) = (pa.variance(), pb.variance());
            let (xa, xb) = (pa.value(), pb.value());
            for c in 0..3 {
                ma[c] += xa[c];
                mb[c] += xb[c];
                let s2 = va[c] + vb[c] + (1e-3 * xb[c]).powi(2) + 1e-10;
                z2 += (xa[c] - xb[c]).powi(2) / s2;
                n += 1;
            }
        }
        let bias = [0, 1, 2].map(|c| (ma[c] - mb[c]) / mb[c]);
        let z2 = z2 / n as f64;
        eprintln!("{what}: majorant grid vs one majorant: bias {bias:+.4?}, mean z² {z2:.3}");
        assert!(bias.iter().all(|b| b.abs() < 0.02), "{what}: {bias:?}");
        assert!(z2 < 1.4, "{what}: mean z² {z2}");
    }
}
