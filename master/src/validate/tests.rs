//! Tests of submission and block checks: each refusal names what is wrong.

use super::*;
use glam::{Mat4, Vec3};
use rayfarm_core::description::*;
use rayfarm_protocol::Split;

/// A small valid scene with one mesh: a quad under a point light.
pub(crate) fn sample_submission() -> Submission {
    let mesh = MeshData {
        positions: vec![
            Vec3::new(-1.0, 0.0, -1.0),
            Vec3::new(1.0, 0.0, -1.0),
            Vec3::new(1.0, 0.0, 1.0),
            Vec3::new(-1.0, 0.0, 1.0),
        ],
        normals: vec![],
        uvs: vec![],
        indices: vec![0, 1, 2, 0, 2, 3],
    };
    let bytes = mesh.encode();
    let id = rayfarm_core::AssetId::of(&bytes);
    let description = SceneDescription {
        spectra: Vec::new(),
        media: Vec::new(),
        camera_medium: None,
        camera: CameraDesc {
            camera_from_world: Mat4::from_translation(Vec3::new(0.0, -1.0, 3.0)),
            fov_deg: 45.0,
            lens_radius: 0.0,
            focal_distance: 1e6,
            screen_window: None,
            projection: Default::default(),
        },
        film: FilmDesc {
            width: 16,
            height: 12,
            filename: "t.exr".into(),
            sensor: Default::default(),
            crop: None,
        },
        sampler: SamplerDesc {
            kind: SamplerKind::Sobol,
            samples_per_pixel: 4,
            seed: 0,
        },
        filter: FilterDesc {
            kind: FilterKind::Box,
            radius: [0.5, 0.5],
        },
        integrator: IntegratorDesc {
            colour: rayfarm_core::description::ColourMode::Rgb,
            light_sampler: Default::default(),
            kind: IntegratorKind::Path,
            max_depth: 5,
            rr_depth: IntegratorDesc::DEFAULT_RR_DEPTH,
            max_component_value: None,
            requested: None,
        },
        textures: vec![],
        materials: vec![MaterialDesc::Diffuse {
            reflectance: RgbTexture::Constant(Vec3::splat(0.5)),
        }],
        shapes: vec![ShapeDesc {
            kind: ShapeKind::Mesh { asset: id },
            world_from_object: Mat4::IDENTITY,
            material: 0,
            area_light: None,
            reverse_orientation: false,
            alpha: None,
            medium_interface: None,
        }],
        lights: vec![LightDesc::Point {
            spectrum: None,
            position: Vec3::new(0.0, 3.0, 0.0),
            intensity: Vec3::splat(10.0),
        }],
        assets: vec![id],
    };
    Submission {
        name: "quad".into(),
        description,
        assets: vec![(id, bytes)],
        priority: 0,
        split: Split::Pixels,
        buckets: 4,
        target_error: None,
    }
}

#[test]
fn a_good_scene_passes_with_its_assets() {
    let s = sample_submission();
    let store = validate(&s, &Limits::default()).unwrap();
    assert!(store.contains(&s.description.assets[0]));
}

/// `sample_submission` with its quad textured by an image file of `bytes`.
fn with_image(format: rayfarm_core::texture::ImageFormat, bytes: Vec<u8>) -> Submission {
    use rayfarm_core::description::{ColorEncoding, ImageTextureDesc};
    let mut s = sample_submission();
    let file = ImageFile { format, bytes }.encode();
    let id = rayfarm_core::AssetId::of(&file);
    s.description
        .textures
        .push(TextureDesc::Image(ImageTextureDesc::new(
            id,
            ColorEncoding::Srgb,
        )));
    s.description.materials[0] = MaterialDesc::Diffuse {
        reflectance: RgbTexture::Texture(0),
    };
    s.description.assets.push(id);
    s.assets.push((id, file));
    s
}

#[test]
fn an_image_asset_is_decoded_at_submit_and_a_bad_one_refused() {
    use rayfarm_core::texture::ImageFormat;
    let pfm = |n: usize| {
        let mut b = b"Pf\n2 1\n-1\n".to_vec();
        b.extend(std::iter::repeat_n(0.5f32.to_le_bytes(), n).flatten());
        b
    };
    let ok = with_image(ImageFormat::Pfm, pfm(2));
    assert!(validate(&ok, &Limits::default()).is_ok());
    // One texel short: the file does not decode, and the asset is named.
    let short = with_image(ImageFormat::Pfm, pfm(1));
    let e = validate(&short, &Limits::default()).unwrap_err().0;
    let id = short.description.assets[1].to_hex();
    assert!(e.starts_with(&format!("asset {id}: not an image")), "{e}");
    let png = with_image(ImageFormat::Png, b"\x89PNG\r\n\x1a\n".to_vec());
    let e = validate(&png, &Limits::default()).unwrap_err().0;
    assert!(e.contains("not a valid PNG"), "{e}");
    // Not in the asset list: refused like a mesh would be.
    let mut unlisted = with_image(ImageFormat::Pfm, pfm(2));
    unlisted.description.assets.pop();
    let e = validate(&unlisted, &Limits::default()).unwrap_err().0;
    assert!(e.contains("textures[0]: image asset"), "{e}");
    // Listed and sent, but nothing uses it.
    let mut unused = with_image(ImageFormat::Pfm, pfm(2));
    unused.description.textures.clear();
    unused.description.materials[0] = MaterialDesc::Diffuse {
        reflectance: RgbTexture::Constant(Vec3::ONE),
    };
    let e = validate(&unused, &Limits::default()).unwrap_err().0;
    assert!(
        e.contains("listed but no shape, texture or material uses it"),
        "{e}"
    );
}

#[test]
fn a_nanovdb_asset_is_checked_at_submit_and_a_bad_one_refused() {
    use rayfarm_core::description::{MediumDesc, MediumKind, MediumSpectrum, NanoVdbDesc};
    let file = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../core/tests/data/pbrt_v4/medium_nanovdb.nvdb"
    ))
    .unwrap();
    let with_file = |bytes: Vec<u8>| {
        let mut s = sample_submission();
        let id = rayfarm_core::AssetId::of(&bytes);
        let one = MediumSpectrum {
            rgb: glam::Vec3::ONE,
            spectrum: None,
        };
        s.description.media.push(MediumDesc {
            name: "vdb".into(),
            kind: MediumKind::NanoVdb(NanoVdbDesc {
                asset: id,
                file: "m.nvdb".into(),
                density_grid: "density".into(),
                temperature_grid: "temperature".into(),
                le_scale: 1.0,
                temperature: rayfarm_core::description::Temperature {
                    offset: 0.0,
                    scale: 1.0,
                },
            }),
            world_from_medium: glam::Mat4::IDENTITY,
            sigma_a: one,
            sigma_s: one,
            g: 0.0,
            le: glam::Vec3::ZERO,
            le_spectrum: None,
        });
        s.description.assets.push(id);
        s.assets.push((id, bytes));
        s
    };
    assert!(validate(&with_file(file.clone()), &Limits::default()).is_ok());
    let half = with_file(file[..file.len() / 2].to_vec());
    let id = half.description.assets.last().unwrap().to_hex();
    let e = validate(&half, &Limits::default()).unwrap_err().0;
    assert!(
        e.starts_with(&format!("asset {id}: not a NanoVDB medium")) && e.contains("truncated"),
        "{e}"
    );
    let mut unlisted = with_file(file);
    unlisted.description.assets.pop();
    let e = validate(&unlisted, &Limits::default()).unwrap_err().0;
    assert!(e.contains("media[0]: NanoVDB asset"), "{e}");
}

#[test]
fn a_measured_asset_is_checked_at_submit_and_a_bad_one_refused() {
    use rayfarm_core::bsdf::measured::synth;
    let with_table = |bytes: Vec<u8>| {
        let mut s = sample_submission();
        let id = rayfarm_core::AssetId::of(&bytes);
        s.description.materials[0] = MaterialDesc::Measured { asset: id };
        s.description.assets.push(id);
        s.assets.push((id, bytes));
        s
    };
    let res = synth::Resolution {
        theta: 3,
        vndf: 6,
        values: 4,
    };
    let table = synth::lambertian(&[(400.0, 0.5), (700.0, 0.5)], res);
    assert!(validate(&with_table(table.encode()), &Limits::default()).is_ok());
    // A table whose σ is not positive decodes but is refused, naming the asset.
    let mut bad_sigma = table.clone();
    bad_sigma.sigma.values[0] = -1.0;
    let bad = with_table(bad_sigma.encode());
    let id = bad.description.assets[1].to_hex();
    let e = validate(&bad, &Limits::default()).unwrap_err().0;
    assert!(
        e.starts_with(&format!("asset {id}: not a measured BRDF")),
        "{e}"
    );
    assert!(e.contains("sigma"), "{e}");
    let mut unlisted = with_table(table.encode());
    unlisted.description.assets.pop();
    let e = validate(&unlisted, &Limits::default()).unwrap_err().0;
    assert!(e.contains("materials[0]: measured asset"), "{e}");
}

#[test]
fn images_claiming_more_than_the_limit_are_refused_with_the_figure_before_decoding() {
    use rayfarm_core::texture::ImageFormat;
    // A header claiming 16000² RGB floats (2.9 GiB) and not one texel.
    let bomb = with_image(ImageFormat::Pfm, b"PF\n16000 16000\n-1\n".to_vec());
    let e = validate(&bomb, &Limits::default()).unwrap_err().0;
    assert_eq!(e, "images decode to 2.9 GiB, more than the 2.0 GiB limit");
    // Under a larger limit the header passes and the texels are checked (there are none).
    let roomy = Limits {
        max_image_bytes: 4 << 30,
        ..Limits::default()
    };
    let e = validate(&bomb, &roomy).unwrap_err().0;
    assert!(
        e.contains("not an image") && e.contains("bytes of texels"),
        "{e}"
    );
    // The limit counts every image of the submission.
    let mut pfm = b"Pf\n512 512\n-1\n".to_vec();
    pfm.extend(std::iter::repeat_n(0u8, 512 * 512 * 4));
    let one = with_image(ImageFormat::Pfm, pfm);
    let tight = Limits {
        max_image_bytes: 1 << 20,
        ..Limits::default()
    };
    assert!(validate(&one, &tight).is_ok());
    let tighter = Limits {
        max_image_bytes: (1 << 20) - 1,
        ..Limits::default()
    };
    let e = validate(&one, &tighter).unwrap_err().0;
    assert_eq!(e, "images decode to 1 MiB, more than the 1 MiB limit");
}

#[test]
fn a_poison_filter_depth_or_texture_bomb_is_refused_naming_the_field() {
    let mut s = sample_submission();
    s.description.filter = FilterDesc {
        kind: FilterKind::Gaussian { sigma: 0.5 },
        radius: [1e8, 1e8],
    };
    let e = validate(&s, &Limits::default()).unwrap_err().0;
    assert!(
        e.starts_with("filter xradius 100000000: must be positive"),
        "{e}"
    );
    let mut s = sample_submission();
    s.description.integrator.max_depth = u32::MAX;
    let e = validate(&s, &Limits::default()).unwrap_err().0;
    assert!(e.starts_with("integrator maxdepth 4294967295"), "{e}");
    let mut s = sample_submission();
    s.description
        .textures
        .push(TextureDesc::Constant(Vec3::ONE));
    for i in 0..40 {
        s.description.textures.push(TextureDesc::Mix {
            tex1: RgbTexture::Texture(i),
            tex2: RgbTexture::Texture(i),
            amount: RgbTexture::Constant(Vec3::splat(0.5)),
        });
    }
    let e = validate(&s, &Limits::default()).unwrap_err().0;
    assert!(e.starts_with("textures: texture 10 evaluates 2047"), "{e}");
}

#[test]
fn a_texture_cycle_is_refused_at_submit() {
    let mut s = sample_submission();
    s.description.textures.push(TextureDesc::Scale {
        tex: RgbTexture::Texture(0),
        scale: RgbTexture::Constant(Vec3::ONE),
    });
    let e = validate(&s, &Limits::default()).unwrap_err().0;
    assert!(e.contains("textures: texture 0 reads texture 0"), "{e}");
}

#[test]
fn tampered_asset_bytes_are_refused_naming_the_asset() {
    let mut s = sample_submission();
    s.assets[0].1[0] ^= 1;
    let e = validate(&s, &Limits::default()).unwrap_err().0;
    assert!(e.starts_with("assets[0]: bytes hash to"), "{e}");
}

#[test]
fn missing_asset_is_refused() {
    let mut s = sample_submission();
    s.assets.clear();
    let e = validate(&s, &Limits::default()).unwrap_err().0;
    assert!(e.contains("listed but its bytes were not sent"), "{e}");
}

#[test]
fn bounds_are_enforced_with_the_field_named() {
    let mut s = sample_submission();
    s.description.film.width = 0;
    assert!(
        validate(&s, &Limits::default())
            .unwrap_err()
            .0
            .contains("film resolution 0x12")
    );
    let mut s = sample_submission();
    s.description.sampler.samples_per_pixel = 0;
    assert!(
        validate(&s, &Limits::default())
            .unwrap_err()
            .0
            .contains("pixelsamples 0")
    );
    let mut s = sample_submission();
    s.description.shapes[0].material = 3;
    assert!(
        validate(&s, &Limits::default())
            .unwrap_err()
            .0
            .contains("shapes[0].material: 3")
    );
}

#[test]
fn a_bad_target_error_is_refused_naming_the_field() {
    for e in [0.0, 1.0, -0.5, 2.0, f64::NAN, f64::INFINITY] {
        let mut s = sample_submission();
        s.target_error = Some(e);
        let msg = validate(&s, &Limits::default()).unwrap_err().0;
        assert!(msg.starts_with("target_error "), "{e}: {msg}");
        assert!(msg.contains("(0, 1)"), "{msg}");
    }
    let mut s = sample_submission();
    s.target_error = Some(0.05);
    assert!(validate(&s, &Limits::default()).is_ok());
    s.description.sampler.samples_per_pixel = 1 << 21;
    let msg = validate(&s, &Limits::default()).unwrap_err().0;
    assert!(msg.starts_with("max_spp 2097152: must be 1..="), "{msg}");
}

#[test]
fn a_blank_long_or_control_character_name_is_refused() {
    for (name, says) in [
        ("", "not all blank"),
        ("  ", "not all blank"),
        (&"x".repeat(MAX_NAME + 1)[..], "1..=256 characters"),
        ("shot\n010", "no control characters"),
        ("\u{1b}[2Jshot", "no control characters"),
    ] {
        let mut s = sample_submission();
        s.name = name.to_string();
        let msg = validate(&s, &Limits::default()).unwrap_err().0;
        assert!(
            msg.starts_with("name ") && msg.contains(says),
            "{name:?}: {msg}"
        );
    }
    let mut s = sample_submission();
    s.name = "sh010/frame.0042 — é".repeat(12);
    assert!(validate(&s, &Limits::default()).is_ok());
}

fn block() -> PixelBlock {
    use rayfarm_core::{Bucket, Rect, SampleRange};
    let mut b = PixelBlock::new(Bucket {
        rect: Rect {
            x0: 2,
            y0: 3,
            x1: 4,
            y1: 5,
        },
        samples: SampleRange { start: 0, end: 4 },
    });
    for p in &mut b.pixels {
        for _ in 0..4 {
            p.add_sample([MAX_SAMPLE as f32, 0.5, 0.0], 1.0);
        }
    }
    b
}

#[test]
fn an_honest_block_passes_even_at_the_largest_samples() {
    assert_eq!(check_block(&block()), Ok(()));
}

#[test]
fn a_block_no_render_could_make_is_refused_naming_the_pixel() {
    let mut b = block();
    b.pixels[3].samples += 1;
    let e = check_block(&b).unwrap_err().0;
    assert!(
        e.contains("pixel (3, 4): 5 samples") && e.contains("range has 4"),
        "{e}"
    );
    // Fewer is no honest render either: every sample lands in its pixel.
    let mut b = block();
    b.pixels[2].samples -= 1;
    let e = check_block(&b).unwrap_err().0;
    assert!(e.contains("pixel (2, 4): 3 samples and 0 bad"), "{e}");

    let mut b = block();
    b.pixels[1].rgb[2] = i128::MAX;
    let e = check_block(&b).unwrap_err().0;
    assert!(e.contains("pixel (3, 3): sums beyond"), "{e}");

    let mut b = block();
    b.pixels[0].weight = i128::MIN;
    assert!(
        check_block(&b).is_err(),
        "a weight that would overflow the film"
    );

    let mut b = block();
    b.pixels[0].rgb_sq[0] = -1;
    assert!(check_block(&b).is_err(), "a negative second moment");

    let mut b = block();
    b.pixels[0].time_ns = u64::MAX;
    assert!(check_block(&b).unwrap_err().0.contains("render time"));

    let mut b = block();
    b.pixels[0].rays = u64::MAX;
    assert!(check_block(&b).unwrap_err().0.contains("rays for"));

    let mut b = block();
    b.pixels.pop();
    assert!(check_block(&b).unwrap_err().0.contains("holds 3 pixels"));

    let mut b = block();
    b.bucket.samples.end = 0;
    assert!(check_block(&b).unwrap_err().0.contains("empty bucket"));
}

#[test]
fn a_scene_over_the_size_limit_is_refused() {
    let s = sample_submission();
    let limits = Limits {
        max_scene_bytes: 100,
        ..Limits::default()
    };
    let e = validate(&s, &limits).unwrap_err().0;
    assert!(
        e.starts_with("scene: ") && e.contains("more than 100"),
        "{e}"
    );
}

#[test]
fn bad_photon_parameters_are_refused_naming_the_field() {
    use rayfarm_core::description::{IntegratorKind, PhotonDesc};
    let with = |radius: f32, photons_per_pass| {
        let mut s = sample_submission();
        s.description.integrator.kind = IntegratorKind::Sppm(PhotonDesc {
            radius,
            photons_per_pass,
        });
        validate(&s, &Limits::default())
    };
    assert!(with(0.5, None).is_ok());
    assert!(with(0.5, Some(1000)).is_ok());
    let e = with(f32::NAN, None).unwrap_err().0;
    assert!(e.contains("radius"), "{e}");
    let e = with(0.5, Some(MAX_PHOTONS_PER_PASS + 1)).unwrap_err().0;
    assert!(e.contains("photonsperiteration"), "{e}");
    // causticpath: the same checks, and no radius (automatic) is fine.
    let caustic = |radius: Option<f32>, photons_per_pass| {
        let mut s = sample_submission();
        s.description.integrator.kind =
            IntegratorKind::CausticPath(rayfarm_core::description::CausticDesc {
                radius,
                photons_per_pass,
            });
        validate(&s, &Limits::default())
    };
    assert!(caustic(None, None).is_ok());
    assert!(caustic(Some(2.0), Some(1000)).is_ok());
    let e = caustic(Some(-1.0), None).unwrap_err().0;
    assert!(e.contains("radius -1"), "{e}");
    let e = caustic(None, Some(0)).unwrap_err().0;
    assert!(e.contains("photonsperiteration 0"), "{e}");
}

#[test]
fn mesh_with_out_of_range_index_is_refused() {
    let mut s = sample_submission();
    let mut mesh = MeshData::decode(&s.assets[0].1).unwrap();
    mesh.indices[5] = 17;
    let bytes = mesh.encode();
    let id = rayfarm_core::AssetId::of(&bytes);
    s.assets = vec![(id, bytes)];
    s.description.assets = vec![id];
    s.description.shapes[0].kind = ShapeKind::Mesh { asset: id };
    let e = validate(&s, &Limits::default()).unwrap_err().0;
    assert!(e.contains("index 17 but only 4 vertices"), "{e}");
}

#[test]
fn patches_are_checked_four_indices_a_patch_and_subdivision_meshes_as_meshes() {
    let mut s = sample_submission();
    let mut mesh = MeshData::decode(&s.assets[0].1).unwrap();
    // The quad as one bilinear patch (p00, p10, p01, p11), and as its control mesh.
    let tris = mesh.encode();
    let tri_id = rayfarm_core::AssetId::of(&tris);
    mesh.indices = vec![0, 1, 3, 2];
    let patch = mesh.encode();
    let patch_id = rayfarm_core::AssetId::of(&patch);
    s.assets = vec![(patch_id, patch), (tri_id, tris)];
    s.description.assets = vec![patch_id, tri_id];
    s.description.shapes[0].kind = ShapeKind::Bilinear { asset: patch_id };
    let mut sub = s.description.shapes[0].clone();
    sub.kind = ShapeKind::LoopSubdiv {
        asset: tri_id,
        levels: 2,
    };
    s.description.shapes.push(sub);
    assert!(validate(&s, &Limits::default()).is_ok());
    // Six indices are no whole number of patches.
    mesh.indices = vec![0, 1, 3, 2, 0, 1];
    let bad = mesh.encode();
    let bad_id = rayfarm_core::AssetId::of(&bad);
    s.assets[0] = (bad_id, bad);
    s.description.assets[0] = bad_id;
    s.description.shapes[0].kind = ShapeKind::Bilinear { asset: bad_id };
    let e = validate(&s, &Limits::default()).unwrap_err().0;
    assert!(e.contains("not a multiple of 4"), "{e}");
}
