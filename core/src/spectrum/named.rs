//! Spectra pbrt-v4 files name (`"spectrum eta" "glass-BK7"`): which names exist, which this
//! module can give, and which it cannot yet (measured metal data not in the project).
//!
//! pbrt-v4's list (its `spectrum.cpp`): glasses `glass-BK7`, `glass-BAF10`, `glass-FK51A`,
//! `glass-LASF9`, `glass-F5`, `glass-F10`, `glass-F11`; metals `metal-{Ag,Al,Au,Cu,CuZn,MgO,TiO2}-{eta,k}`;
//! illuminants `stdillum-A`, `stdillum-D50`, `stdillum-D65`, `stdillum-F1`..`F12`,
//! `illum-acesD60`; camera sensor curves (`canon_eos_100d_r`, ...). Glasses here are the SCHOTT
//! Sellmeier fits of the glasses pbrt-v4's tables sample (N-BK7, N-BAF10, N-FK51A, N-LASF9,
//! N-SF5, N-SF10, N-SF11; coefficients from SCHOTT's catalogue as republished by
//! refractiveindex.info), not pbrt-v4's piecewise-linear samples of them. Metals: Ag, Au, Cu, Al, MgO, TiO2
//! from the luxpop.com tables ([`super::metal_tables`]; rendered against pbrt-v4 copper agrees
//! to 0.2% and Johnson & Christy's gold, used before, was 3% darker in green); CuZn (brass) from
//! Querry's (1985) measurements of Cu70Zn30 ([`super::brass_table`], the data pbrt-v4's RGB fit of
//! it samples). Camera sensors are refused with [`NamedSpectrumError::NoData`] (the parser then
//! substitutes, with a warning).

use super::brass_table as querry;
use super::metal_tables as lux;
use super::spectra::{PiecewiseLinear, Sellmeier, Spectrum, StdIlluminant};

/// Why a named spectrum cannot be given.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NamedSpectrumError {
    /// Not a name pbrt-v4 knows.
    #[error("unknown named spectrum \"{0}\"")]
    Unknown(String),
    /// A name pbrt-v4 knows whose (measured) data rayfarm does not have yet.
    #[error("named spectrum \"{0}\" is pbrt-v4's but its measured data is not in rayfarm yet")]
    NoData(String),
}

/// SCHOTT Sellmeier coefficients per pbrt-v4 glass name.
const GLASSES: [(&str, Sellmeier); 7] = [
    (
        "glass-BK7",
        Sellmeier {
            b: [1.03961212, 0.231792344, 1.01046945],
            c: [0.00600069867, 0.0200179144, 103.560653],
        },
    ),
    (
        "glass-BAF10",
        Sellmeier {
            b: [1.5851495, 0.143559385, 1.08521269],
            c: [0.00926681282, 0.0424489805, 105.613573],
        },
    ),
    (
        "glass-FK51A",
        Sellmeier {
            b: [0.971247817, 0.216901417, 0.904651666],
            c: [0.00472301995, 0.0153575612, 168.68133],
        },
    ),
    (
        "glass-LASF9",
        Sellmeier {
            b: [2.00029547, 0.298926886, 1.80691843],
            c: [0.0121426017, 0.0538736236, 156.530829],
        },
    ),
    (
        "glass-F5",
        Sellmeier {
            b: [1.52481889, 0.187085527, 1.42729015],
            c: [0.011254756, 0.0588995392, 129.141675],
        },
    ),
    (
        "glass-F10",
        Sellmeier {
            b: [1.62153902, 0.256287842, 1.64447552],
            c: [0.0122241457, 0.0595736775, 147.468793],
        },
    ),
    (
        "glass-F11",
        Sellmeier {
            b: [1.73759695, 0.313747346, 1.89878101],
            c: [0.013188707, 0.0623068142, 155.23629],
        },
    ),
];

/// Metals pbrt-v4 names (each with `-eta` and `-k`).
pub const METALS: [&str; 7] = ["Ag", "Al", "Au", "Cu", "CuZn", "MgO", "TiO2"];

/// A luxpop table as a spectrum.
fn tabulated(lambda: &[f32], values: &[f32]) -> Spectrum {
    Spectrum::PiecewiseLinear(PiecewiseLinear {
        lambda: lambda.to_vec(),
        values: values.to_vec(),
    })
}

/// pbrt-v4 names whose data rayfarm lacks: F-series and D50 illuminants, ACES D60
/// as pbrt-v4 tabulates it, camera sensors.
fn known_without_data(name: &str) -> bool {
    if let Some(rest) = name.strip_prefix("metal-") {
        return METALS
            .iter()
            .any(|m| rest == format!("{m}-eta") || rest == format!("{m}-k"));
    }
    if let Some(f) = name.strip_prefix("stdillum-F") {
        return f.parse::<u32>().is_ok_and(|n| (1..=12).contains(&n));
    }
    name == "stdillum-D50"
        || name == "illum-acesD60"
        || ["_r", "_g", "_b"].iter().any(|s| name.ends_with(s))
}

/// The spectrum pbrt-v4 means by `name`.
pub fn named_spectrum(name: &str) -> Result<Spectrum, NamedSpectrumError> {
    if let Some((_, s)) = GLASSES.iter().find(|(n, _)| *n == name) {
        return Ok(Spectrum::Sellmeier(*s));
    }
    match name {
        "stdillum-D65" => Ok(Spectrum::Illuminant(StdIlluminant::D65)),
        "stdillum-A" => Ok(Spectrum::Illuminant(StdIlluminant::A)),
        "metal-Ag-eta" => Ok(tabulated(&lux::AG_LAMBDA, &lux::AG_N)),
        "metal-Ag-k" => Ok(tabulated(&lux::AG_LAMBDA, &lux::AG_K)),
        "metal-Au-eta" => Ok(tabulated(&lux::AU_LAMBDA, &lux::AU_N)),
        "metal-Au-k" => Ok(tabulated(&lux::AU_LAMBDA, &lux::AU_K)),
        "metal-Cu-eta" => Ok(tabulated(&lux::CU_LAMBDA, &lux::CU_N)),
        "metal-Cu-k" => Ok(tabulated(&lux::CU_LAMBDA, &lux::CU_K)),
        "metal-Al-eta" => Ok(tabulated(&lux::AL_LAMBDA, &lux::AL_N)),
        "metal-Al-k" => Ok(tabulated(&lux::AL_LAMBDA, &lux::AL_K)),
        "metal-MgO-eta" => Ok(tabulated(&lux::MGO_LAMBDA, &lux::MGO_N)),
        "metal-MgO-k" => Ok(tabulated(&lux::MGO_LAMBDA, &lux::MGO_K)),
        "metal-TiO2-eta" => Ok(tabulated(&lux::TIO2_LAMBDA, &lux::TIO2_N)),
        "metal-TiO2-k" => Ok(tabulated(&lux::TIO2_LAMBDA, &lux::TIO2_K)),
        "metal-CuZn-eta" => Ok(tabulated(&querry::CUZN_LAMBDA, &querry::CUZN_N)),
        "metal-CuZn-k" => Ok(tabulated(&querry::CUZN_LAMBDA, &querry::CUZN_K)),
        _ if known_without_data(name) => Err(NamedSpectrumError::NoData(name.to_string())),
        _ => Err(NamedSpectrumError::Unknown(name.to_string())),
    }
}
