//! Colour spaces pbrt-v4 names (`srgb`, `rec2020`, `aces2065-1`, `dci-p3`): primaries and an
//! illuminant; the XYZ ↔ RGB matrices are computed from them (the white is the illuminant's
//! own XYZ, Y = 1, as pbrt-v4 derives it), and Bradford white balance.

use std::sync::OnceLock;

use glam::{DMat3, DVec3, Mat3, Vec3};

use super::cie::{DenseSpectrum, d65, daylight_xy};
use super::rgb2spec::RgbToSpectrumTable;

/// An RGB colour space of pbrt-v4 (its `ColorSpace` directive and `Film` parameter).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum ColorSpaceId {
    /// ITU-R BT.709 primaries, D65 (pbrt-v4's default).
    Srgb,
    /// ITU-R BT.2020 primaries, D65.
    Rec2020,
    /// ACES AP0 primaries, ACES white (a CIE daylight at x = 0.32168, y = 0.33767).
    Aces2065_1,
    /// DCI-P3 primaries with a D65 white (pbrt-v4's `dci-p3`).
    DciP3,
}

impl ColorSpaceId {
    /// Every colour space.
    pub const ALL: [ColorSpaceId; 4] = [Self::Srgb, Self::Rec2020, Self::Aces2065_1, Self::DciP3];

    /// The name pbrt-v4 files use.
    pub fn name(self) -> &'static str {
        match self {
            Self::Srgb => "srgb",
            Self::Rec2020 => "rec2020",
            Self::Aces2065_1 => "aces2065-1",
            Self::DciP3 => "dci-p3",
        }
    }

    /// Parses a pbrt-v4 colour-space name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == name)
    }

    /// Chromaticities of the red, green and blue primaries.
    pub fn primaries(self) -> [[f64; 2]; 3] {
        match self {
            Self::Srgb => [[0.64, 0.33], [0.30, 0.60], [0.15, 0.06]],
            Self::Rec2020 => [[0.708, 0.292], [0.170, 0.797], [0.131, 0.046]],
            Self::Aces2065_1 => [[0.7347, 0.2653], [0.0, 1.0], [0.0001, -0.077]],
            Self::DciP3 => [[0.680, 0.320], [0.265, 0.690], [0.150, 0.060]],
        }
    }

    /// The colour space's illuminant, normalised to Y = 1.
    fn make_illuminant(self) -> DenseSpectrum {
        match self {
            Self::Aces2065_1 => DenseSpectrum::from_fn(|l| daylight_xy(0.32168, 0.33767, l)),
            _ => DenseSpectrum::from_fn(d65),
        }
        .normalized_to_unit_y()
    }

    /// The colour space (built once per process).
    pub fn get(self) -> &'static ColorSpace {
        static SPACES: [OnceLock<ColorSpace>; 4] = [
            OnceLock::new(),
            OnceLock::new(),
            OnceLock::new(),
            OnceLock::new(),
        ];
        SPACES[self as usize].get_or_init(|| ColorSpace::new(self))
    }
}

/// A colour space: its illuminant, white, matrices and RGB → spectrum table (built at first use).
#[derive(Debug)]
pub struct ColorSpace {
    /// Which one.
    pub id: ColorSpaceId,
    /// Its illuminant, Y = 1.
    pub illuminant: DenseSpectrum,
    /// XYZ of the illuminant (Y = 1).
    pub white_xyz: [f64; 3],
    /// Linear RGB → XYZ.
    pub xyz_from_rgb: Mat3,
    /// XYZ → linear RGB.
    pub rgb_from_xyz: Mat3,
    /// The same matrices in f64 (fitting, tests).
    pub xyz_from_rgb_f64: DMat3,
    table: OnceLock<RgbToSpectrumTable>,
}

/// XYZ (Y = 1) of chromaticity (x, y).
pub fn xy_to_xyz(x: f64, y: f64) -> DVec3 {
    if y == 0.0 {
        return DVec3::ZERO;
    }
    DVec3::new(x / y, 1.0, (1.0 - x - y) / y)
}

/// Chromaticity (x, y) of an XYZ.
pub fn xyz_to_xy(xyz: [f64; 3]) -> (f64, f64) {
    let s = xyz[0] + xyz[1] + xyz[2];
    (xyz[0] / s, xyz[1] / s)
}

impl ColorSpace {
    fn new(id: ColorSpaceId) -> Self {
        let illuminant = id.make_illuminant();
        let white_xyz = illuminant.xyz();
        let [r, g, b] = id.primaries().map(|p| xy_to_xyz(p[0], p[1]));
        let prim = DMat3::from_cols(r, g, b);
        let scale = prim.inverse() * DVec3::from(white_xyz);
        let xyz_from_rgb_f64 = prim * DMat3::from_diagonal(scale);
        Self {
            id,
            illuminant,
            white_xyz,
            xyz_from_rgb: xyz_from_rgb_f64.as_mat3(),
            rgb_from_xyz: xyz_from_rgb_f64.inverse().as_mat3(),
            xyz_from_rgb_f64,
            table: OnceLock::new(),
        }
    }

    /// Chromaticity of the white.
    pub fn white_xy(&self) -> (f64, f64) {
        xyz_to_xy(self.white_xyz)
    }

    /// XYZ → linear RGB.
    pub fn to_rgb(&self, xyz: [f32; 3]) -> [f32; 3] {
        (self.rgb_from_xyz * Vec3::from(xyz)).to_array()
    }

    /// Linear RGB → XYZ.
    pub fn to_xyz(&self, rgb: [f32; 3]) -> [f32; 3] {
        (self.xyz_from_rgb * Vec3::from(rgb)).to_array()
    }

    /// The RGB → sigmoid-polynomial table, fitted at first use (see [`RgbToSpectrumTable`]).
    pub fn rgb_to_spectrum_table(&self) -> &RgbToSpectrumTable {
        self.table.get_or_init(|| RgbToSpectrumTable::build(self))
    }
}

/// The Bradford cone-response matrix (XYZ → LMS).
const BRADFORD: [[f64; 3]; 3] = [
    [0.8951, 0.2664, -0.1614],
    [-0.7502, 1.7135, 0.0367],
    [0.0389, -0.0685, 1.0296],
];

/// von Kries adaptation in Bradford's cone space from white `src` to white `dst` (chromaticities):
/// an XYZ → XYZ matrix that maps src's white (Y = 1) to dst's (pbrt-v4's `WhiteBalance`).
pub fn white_balance(src: (f64, f64), dst: (f64, f64)) -> DMat3 {
    let lms_from_xyz = DMat3::from_cols_array_2d(&BRADFORD).transpose();
    let s = lms_from_xyz * xy_to_xyz(src.0, src.1);
    let d = lms_from_xyz * xy_to_xyz(dst.0, dst.1);
    lms_from_xyz.inverse() * DMat3::from_diagonal(d / s) * lms_from_xyz
}
