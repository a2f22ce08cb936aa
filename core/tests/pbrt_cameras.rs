//! The orthographic, spherical and realistic cameras against pbrt-v4 itself: each scene of
//! `core/tests/data/pbrt_v4/` named `camera_*` was rendered once by pbrt-v4 at 1024 spp
//! (the command is in `tests/data/pbrt_v4/README.md`); rayfarm's render must give pbrt-v4's
//! mean per channel within 1% and differ from it per pixel by noise only. A camera that
//! looked the wrong way, flipped an axis or stretched the frame moves walls, floor and
//! sphere across pixels by far more than noise.

mod pbrt_support;

const PBRT_SPP: u32 = 1024;

fn check(name: &str, spp: u32) {
    let r = pbrt_support::reported(name, spp, PBRT_SPP, None, &[]);
    assert!(r.max_bias() < 0.01, "{name}: mean off by {:+.4?}", r.bias);
    assert!(r.mean_z2 < 1.0, "{name}: mean z² {}", r.mean_z2);
    assert!(r.outliers < 0.005, "{name}: {} beyond 4σ", r.outliers);
}

/// The same scene with `camera` in place of its own is far from pbrt-v4's image: the
/// comparison sees the projection.
fn wrong_camera_is_seen(name: &str, camera: &str) {
    let path = pbrt_support::data_dir().join(format!("{name}.pbrt"));
    let src = std::fs::read_to_string(&path).unwrap();
    let line = src.lines().find(|l| l.starts_with("Camera")).unwrap();
    let r = pbrt_support::compare_src(name, &src.replace(line, camera), 32, PBRT_SPP, None);
    assert!(
        r.mean_z2 > 10.0,
        "{name} with {camera}: mean z² only {}",
        r.mean_z2
    );
}

#[test]
fn orthographic_camera_over_a_checker_floor() {
    check("camera_ortho", 128);
    wrong_camera_is_seen(
        "camera_ortho",
        "Camera \"perspective\" \"float fov\" [ 40 ]",
    );
}

#[test]
fn spherical_camera_equirectangular() {
    check("camera_equirect", 128);
}

#[test]
fn spherical_camera_equal_area() {
    check("camera_equalarea", 128);
    wrong_camera_is_seen(
        "camera_equalarea",
        "Camera \"spherical\" \"string mapping\" \"equirectangular\"",
    );
}

#[test]
fn realistic_camera_with_a_singlet_lens() {
    check("camera_realistic", 128);
    // Focused elsewhere, the wall's checkers blur: far from pbrt-v4's image.
    wrong_camera_is_seen(
        "camera_realistic",
        "Camera \"realistic\" \"string lensfile\" \"singlet.dat\" \"float aperturediameter\" [ 10 ] \"float focusdistance\" [ 0.6 ]",
    );
}

#[test]
fn realistic_camera_with_a_pentagonal_aperture() {
    check("camera_realistic_pentagon", 128);
}
