//! The NanoVDB reader on the file `tests/data/pbrt_v4/nanovdb_writer.py` wrote
//! (`medium_nanovdb.nvdb`: ZIP codec, a density and a temperature grid): every voxel as the
//! writer computed it, the same grid from an uncompressed copy, and bad files — every
//! truncation, a wrong magic, a reversed byte order, another major version, BLOSC, sizes
//! claimed past the file or past the reader's bound — refused with an error saying what
//! is wrong, without a panic and without allocating what the file claims.

use rayfarm_core::volume::nanovdb::{self, FloatGrid, NanoVdbError};

fn file() -> Vec<u8> {
    std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/pbrt_v4/medium_nanovdb.nvdb"
    ))
    .expect("the test grid")
}

/// The writer's density at voxel (i, j, k) of its 20³ block (`blob` in the writer).
fn blob(i: i32, j: i32, k: i32) -> f32 {
    let c = 9.5f64;
    let (x, y, z) = (
        (f64::from(i) - c) / c,
        (f64::from(j) - c) / c,
        (f64::from(k) - c) / c,
    );
    let r = (x * x + y * y + z * z).sqrt();
    let lump = 1.0 + 0.35 * (3.1 * x).sin() * (2.3 * y).cos() * (2.7 * z + 1.0).sin();
    let v = (1.0 - r * r).max(0.0) * lump * 2.0;
    ((v * 16.0).round() / 16.0) as f32
}

#[test]
fn every_voxel_reads_as_the_writer_wrote_it() {
    let f = file();
    let g = FloatGrid::read(&f, "density")
        .unwrap()
        .expect("a density grid");
    for i in -2..22 {
        for j in -2..22 {
            for k in -2..22 {
                let inside = (0..20).contains(&i) && (0..20).contains(&j) && (0..20).contains(&k);
                let want = if inside { blob(i, j, k) } else { 0.0 };
                assert_eq!(g.value([i, j, k]), want, "({i}, {j}, {k})");
            }
        }
    }
    // World → index: origin (−0.6, 0.35, −0.6), 0.06 a voxel; values at integer indices,
    // trilinear between.
    let at = |i: f32, j: f32, k: f32| {
        g.sample_world(glam::Vec3A::new(
            -0.6 + 0.06 * i,
            0.35 + 0.06 * j,
            -0.6 + 0.06 * k,
        ))
    };
    assert!((at(10.0, 10.0, 10.0) - blob(10, 10, 10)).abs() < 1e-4);
    let mid = 0.5 * (blob(10, 10, 10) + blob(11, 10, 10));
    assert!((at(10.5, 10.0, 10.0) - mid).abs() < 1e-4);
    assert!(FloatGrid::read(&f, "temperature").unwrap().is_some());
    assert!(FloatGrid::read(&f, "velocity").unwrap().is_none());
}

/// The file's segments, with every grid's payload inflated and stored uncompressed.
fn uncompressed(f: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut at = 0;
    while at < f.len() {
        let mut header = f[at..at + 16].to_vec();
        header[14..16].copy_from_slice(&0u16.to_le_bytes());
        let mut meta = f[at + 16..at + 192].to_vec();
        let grid_bytes = u64::from_le_bytes(meta[0..8].try_into().unwrap());
        let file_bytes = u64::from_le_bytes(meta[8..16].try_into().unwrap()) as usize;
        let name_bytes = u32::from_le_bytes(meta[136..140].try_into().unwrap()) as usize;
        meta[8..16].copy_from_slice(&grid_bytes.to_le_bytes());
        meta[168..170].copy_from_slice(&0u16.to_le_bytes());
        let name = &f[at + 192..at + 192 + name_bytes];
        let payload = &f[at + 192 + name_bytes..at + 192 + name_bytes + file_bytes];
        let mut data = Vec::new();
        use std::io::Read;
        flate2::read::ZlibDecoder::new(&payload[8..])
            .read_to_end(&mut data)
            .unwrap();
        assert_eq!(data.len() as u64, grid_bytes);
        out.extend(header);
        out.extend(meta);
        out.extend(name);
        out.extend(data);
        at += 192 + name_bytes + file_bytes;
    }
    out
}

#[test]
fn an_uncompressed_copy_reads_the_same() {
    let f = file();
    let raw = uncompressed(&f);
    assert!(raw.len() > 10 * f.len(), "the ZIP codec compressed it");
    for grid in ["density", "temperature"] {
        let a = FloatGrid::read(&f, grid).unwrap().unwrap();
        let b = FloatGrid::read(&raw, grid).unwrap().unwrap();
        for i in (-1..21).step_by(3) {
            for j in -1..21 {
                for k in -1..21 {
                    assert_eq!(a.value([i, j, k]), b.value([i, j, k]));
                }
            }
        }
    }
}

fn refused(bytes: &[u8]) -> String {
    match FloatGrid::read(bytes, "density") {
        Err(e) => e.to_string(),
        Ok(g) => panic!("accepted: {}", g.is_some()),
    }
}

#[test]
fn every_truncation_is_refused_without_a_panic() {
    for f in [file(), uncompressed(&file())] {
        let step = (f.len() / 400).max(1);
        for n in (0..f.len())
            .step_by(step)
            .chain([1, 15, 16, 191, 192, f.len() - 1])
        {
            let e = refused(&f[..n]);
            assert!(
                e.contains("truncated")
                    || e.contains("empty")
                    || e.contains("ZIP")
                    || e.contains("inflates"),
                "{n} bytes: {e}"
            );
        }
    }
}

#[test]
fn headers_that_lie_are_refused_with_what_is_wrong() {
    let f = file();
    let mut bad = f.clone();
    bad[0] = b'X';
    assert!(
        refused(&bad).contains("not a NanoVDB file"),
        "{}",
        refused(&bad)
    );
    let mut swapped = f.clone();
    swapped[0..8].reverse();
    assert!(refused(&swapped).contains("byte order"));
    let mut v31 = f.clone();
    v31[8..12].copy_from_slice(&((31u32 << 21) | (1 << 10)).to_le_bytes());
    assert!(
        refused(&v31).contains("version 31.1.0"),
        "{}",
        refused(&v31)
    );
    let mut blosc = f.clone();
    blosc[14..16].copy_from_slice(&2u16.to_le_bytes());
    assert!(refused(&blosc).contains("BLOSC"));
    // A grid claiming 2⁶⁰ bytes: refused from its header, nothing allocated.
    let mut huge = f.clone();
    huge[16..24].copy_from_slice(&(1u64 << 60).to_le_bytes());
    let e = refused(&huge);
    assert!(e.contains("claims") && e.contains("at most"), "{e}");
    // Stored data claimed past the file's end.
    let mut long = f.clone();
    long[24..32].copy_from_slice(&(1u64 << 40).to_le_bytes());
    assert!(refused(&long).contains("truncated"));
    // A ZIP stream that inflates to less than its header says.
    let mut short = f.clone();
    let claimed = u64::from_le_bytes(short[16..24].try_into().unwrap());
    short[16..24].copy_from_slice(&(claimed + 4096).to_le_bytes());
    assert!(
        refused(&short).contains("inflates to"),
        "{}",
        refused(&short)
    );
    // Uncompressed: a node offset out of the grid's bytes.
    let mut raw = uncompressed(&f);
    let name = u32::from_le_bytes(raw[152..156].try_into().unwrap()) as usize;
    let grid = 192 + name;
    raw[grid + 672 + 24..grid + 672 + 32].copy_from_slice(&u64::MAX.to_le_bytes());
    assert!(refused(&raw).contains("out of range"), "{}", refused(&raw));
    // A value type other than float.
    let mut raw = uncompressed(&f);
    raw[grid + 636..grid + 640].copy_from_slice(&6u32.to_le_bytes());
    assert!(refused(&raw).contains("not float"));
    assert!(matches!(
        nanovdb::entries(&[]),
        Err(NanoVdbError::Corrupt(_))
    ));
}

#[test]
fn a_scene_naming_a_bad_file_is_refused_at_its_line() {
    let dir = tempfile::tempdir().unwrap();
    let mut bad = file();
    bad.truncate(bad.len() / 2);
    std::fs::write(dir.path().join("half.nvdb"), bad).unwrap();
    std::fs::write(dir.path().join("good.nvdb"), file()).unwrap();
    let scene = |file: &str, grid: &str| {
        format!(
            "Camera \"perspective\" WorldBegin\n\
             MakeNamedMedium \"m\" \"string type\" \"nanovdb\" \"string filename\" \"{file}\" \
             \"string gridname\" \"{grid}\"\n"
        )
    };
    let parse = |src: String| {
        rayfarm_core::parse::parse_pbrt_str(&src, &dir.path().join("s.pbrt"))
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default()
    };
    let e = parse(scene("half.nvdb", "density"));
    assert!(
        e.contains("s.pbrt:2:") && e.contains("half.nvdb") && e.contains("truncated"),
        "{e}"
    );
    let e = parse(scene("good.nvdb", "smoke"));
    assert!(
        e.contains("no grid named \"smoke\"") && e.contains("\"density\", \"temperature\""),
        "{e}"
    );
    let e = parse(scene("none.nvdb", "density"));
    assert!(e.contains("none.nvdb") && e.contains("cannot read"), "{e}");
    assert_eq!(parse(scene("good.nvdb", "density")), "");
}
