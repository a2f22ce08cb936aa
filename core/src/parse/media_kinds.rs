//! The parameters of pbrt-v4's `rgbgrid`, `cloud` and `nanovdb` media (what
//! [`super::media`] does not share among the kinds), with pbrt-v4's names and defaults.
//!
//! Owns reading them and refusing what pbrt-v4 refuses (an `rgbgrid` with neither
//! coefficient grid, `Le` without `sigma_a`, grids of the wrong length; a `nanovdb`
//! without `filename` or without its density grid), and reading a NanoVDB file once:
//! it is checked here (every grid it will be read for decoded, so that a bad file is an
//! error naming it and what is wrong) and kept as an asset of its own bytes. It must not
//! build media.

use super::ParseError;
use super::directives::Builder;
use super::lexer::FileLoc;
use super::params::ParamList;
use crate::description::{CloudDesc, NanoVdbDesc, RgbGridDesc};
use crate::volume::nanovdb;

impl Builder {
    /// `rgbgrid`: `rgb sigma_a`, `rgb sigma_s`, `rgb Le` (one per sample), `nx`, `ny`,
    /// `nz` (default 1), `scale`, `Lescale` (default 1), `p0`, `p1`.
    pub(super) fn rgb_grid(
        &mut self,
        name: &str,
        params: &ParamList,
        loc: &FileLoc,
    ) -> Result<RgbGridDesc, ParseError> {
        let rgbs = |param: &str| -> Result<Option<Vec<[f32; 3]>>, ParseError> {
            let Some(p) = params.find(param) else {
                return Ok(None);
            };
            if p.ty != "rgb" {
                return Err(p.error(format!(
                    "an rgbgrid's \"{param}\" must be \"rgb\" values, one per sample \
                     (pbrt-v4 reads no other type here)"
                )));
            }
            let v = p.nums()?;
            if v.is_empty() || !v.len().is_multiple_of(3) {
                return Err(p.error(format!("expected RGB triples, found {} values", v.len())));
            }
            let out: Vec<[f32; 3]> = v
                .chunks_exact(3)
                .map(|c| [c[0] as f32, c[1] as f32, c[2] as f32])
                .collect();
            if out.iter().flatten().any(|c| !(c.is_finite() && *c >= 0.0)) {
                return Err(p.error("values must be finite and non-negative"));
            }
            Ok(Some(out))
        };
        let (sigma_a, sigma_s, le) = (rgbs("sigma_a")?, rgbs("sigma_s")?, rgbs("Le")?);
        let count = match (&sigma_a, &sigma_s) {
            (None, None) => {
                return Err(loc.error(format!(
                    "medium \"{name}\": an rgbgrid needs \"rgb sigma_a\" and/or \"rgb sigma_s\""
                )));
            }
            (Some(a), Some(s)) if a.len() != s.len() => {
                return Err(loc.error(format!(
                    "medium \"{name}\": {} sigma_a but {} sigma_s samples",
                    a.len(),
                    s.len()
                )));
            }
            (Some(a), _) => a.len(),
            (None, Some(s)) => s.len(),
        };
        if let Some(le) = &le {
            if sigma_a.is_none() {
                return Err(loc.error(format!(
                    "medium \"{name}\": an rgbgrid with \"Le\" needs \"sigma_a\" (pbrt-v4's rule)"
                )));
            }
            if le.len() != count {
                return Err(loc.error(format!(
                    "medium \"{name}\": {} Le samples for {count} coefficients",
                    le.len()
                )));
            }
        }
        let n = super::media::grid_dims(name, params, loc)?;
        let cells: u64 = n.iter().map(|&v| u64::from(v)).product();
        if cells != count as u64 {
            return Err(loc.error(format!(
                "medium \"{name}\": {count} samples for a {}×{}×{} grid",
                n[0], n[1], n[2]
            )));
        }
        if cells > crate::bounds::MAX_GRID_VALUES {
            return Err(loc.error(format!(
                "medium \"{name}\": {cells} samples, at most {} are accepted",
                crate::bounds::MAX_GRID_VALUES
            )));
        }
        let (p0, p1) = self.medium_box(name, params, loc)?;
        let scale = params.float("scale", 1.0)?;
        let le_scale = params.float("Lescale", 1.0)?;
        if !(scale.is_finite() && scale >= 0.0 && le_scale.is_finite() && le_scale >= 0.0) {
            return Err(loc.error(format!(
                "medium \"{name}\": scale and Lescale must be finite and non-negative"
            )));
        }
        Ok(RgbGridDesc {
            n,
            sigma_a,
            sigma_s,
            le,
            scale,
            le_scale,
            p0,
            p1,
        })
    }

    /// `cloud`: `density` (1), `wispiness` (1), `frequency` (5), `p0`, `p1`.
    pub(super) fn cloud(
        &mut self,
        name: &str,
        params: &ParamList,
        loc: &FileLoc,
    ) -> Result<CloudDesc, ParseError> {
        let density = params.float("density", 1.0)?;
        let wispiness = params.float("wispiness", 1.0)?;
        let frequency = params.float("frequency", 5.0)?;
        if ![density, wispiness, frequency]
            .iter()
            .all(|v| v.is_finite())
        {
            return Err(loc.error(format!(
                "medium \"{name}\": density, wispiness and frequency must be finite"
            )));
        }
        let (p0, p1) = self.medium_box(name, params, loc)?;
        Ok(CloudDesc {
            density,
            wispiness,
            frequency,
            p0,
            p1,
        })
    }

    /// `nanovdb`: `filename` (required), `gridname` ("density"), `temperaturename`
    /// ("temperature"), `Lescale` (1) and the temperature's offset and scale. The file is
    /// read and checked here, and becomes an asset.
    pub(super) fn nanovdb(
        &mut self,
        name: &str,
        params: &ParamList,
        loc: &FileLoc,
    ) -> Result<NanoVdbDesc, ParseError> {
        let file = params
            .string("filename")?
            .ok_or_else(|| {
                loc.error(format!(
                    "medium \"{name}\": nanovdb needs \"string filename\""
                ))
            })?
            .to_owned();
        let density_grid = params.string("gridname")?.unwrap_or("density").to_owned();
        let temperature_grid = params
            .string("temperaturename")?
            .unwrap_or("temperature")
            .to_owned();
        let le_scale = params.float("Lescale", 1.0)?;
        if !(le_scale.is_finite() && le_scale >= 0.0) {
            return Err(loc.error(format!(
                "medium \"{name}\": Lescale must be finite and non-negative"
            )));
        }
        let temperature = self.temperature(name, params, loc)?;
        let path = self
            .resolve(&file)
            .map_err(|m| loc.error(format!("nanovdb filename {m}")))?;
        let error = |e: String| loc.error(format!("NanoVDB file \"{file}\": {e}"));
        let bytes = std::fs::read(&path).map_err(|e| error(format!("cannot read: {e}")))?;
        let bytes: Vec<u8> = bytes;
        nanovdb::check_file(&bytes, &density_grid, &temperature_grid).map_err(error)?;
        let asset = self.assets.insert(bytes);
        Ok(NanoVdbDesc {
            asset,
            file,
            density_grid,
            temperature_grid,
            le_scale,
            temperature,
        })
    }
}
