//! The RGL tensor file (`.bsdf`, Dupuy & Jakob 2018) as pbrt-v4's `measured` material
//! reads it, and the compact decoded form that travels as an asset.
//!
//! A tensor file is: the 12 bytes `tensor_file\0`, a version (two bytes, 1 and 0), a
//! little-endian `u32` field count, then per field a `u16` name length and the name, a
//! `u16` rank, a `u8` type code (1–8 the integers from `u8` to `i64`, 9–11 `f16`, `f32`,
//! `f64`), a `u64` byte offset of its data in the file and one `u64` per dimension.
//! [`MeasuredTable::read`] checks everything before it allocates (every size against the
//! file's length) and refuses, naming the field, what pbrt-v4 would refuse or read out
//! of bounds: a missing field, a wrong type or shape, a parameter axis that is not
//! increasing, a table that is not finite, a negative D, a σ that is not positive or a
//! sampling table with no mass.
//!
//! Owns the file format and [`MeasuredTable`]'s encoding; building the warps from a table
//! is [`super::MeasuredBrdf`]'s. It must not evaluate the BRDF.

use serde::{Deserialize, Serialize};

/// Why a tensor file or an encoded table was refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FormatError {
    /// Fewer bytes than the structure needs.
    #[error("truncated: {0}")]
    Truncated(String),
    /// Not a tensor file.
    #[error("not a tensor file (its first 12 bytes are not \"tensor_file\\0\")")]
    BadHeader,
    /// A version other than 1.0.
    #[error("tensor file version {0}.{1}, only 1.0 is read")]
    Version(u8, u8),
    /// A type code outside 1–11.
    #[error("field \"{0}\": unknown type code {1}")]
    UnknownType(String, u8),
    /// A field pbrt-v4 needs is absent.
    #[error("missing field \"{0}\"")]
    MissingField(&'static str),
    /// A field of the wrong type, rank or size.
    #[error("field \"{field}\": {why}")]
    Shape {
        /// The field.
        field: &'static str,
        /// What is wrong.
        why: String,
    },
    /// Values that cannot make a BRDF.
    #[error("field \"{field}\": {why}")]
    Values {
        /// The field.
        field: &'static str,
        /// What is wrong.
        why: String,
    },
    /// The encoded asset does not decode.
    #[error("not a measured BRDF asset: {0}")]
    Encoding(String),
}

/// A 2D table of `ny` rows of `nx` values (`nx` contiguous), one per slice of its
/// parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Grid {
    /// Columns.
    pub nx: u32,
    /// Rows.
    pub ny: u32,
    /// `slices × ny × nx` values.
    pub values: Vec<f32>,
}

/// What pbrt-v4 reads of an RGL file, checked: the asset's content.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MeasuredTable {
    /// Azimuths of the outgoing direction the tables are given at (radians, increasing);
    /// one or two for an isotropic material.
    pub phi_i: Vec<f32>,
    /// Elevations of the outgoing direction (radians, increasing).
    pub theta_i: Vec<f32>,
    /// Wavelengths of `spectra` (nm, increasing).
    pub wavelengths: Vec<f32>,
    /// The microfacet distribution D over (θ, φ) of the normal, warped to [0, 1]².
    pub ndf: Grid,
    /// The projected area σ over (θ, φ) of the outgoing direction, warped to [0, 1]².
    pub sigma: Grid,
    /// The visible normals' distribution, per (φi, θi) slice.
    pub vndf: Grid,
    /// The luminance of the stored BRDF values, per (φi, θi) slice, for sampling.
    pub luminance: Grid,
    /// The stored BRDF values (f cos θ / pdf), per (φi, θi, λ) slice, on luminance's grid.
    pub spectra: Grid,
    /// The file's `jacobian` flag (read, unused, as in pbrt-v4).
    pub jacobian: bool,
    /// The file's description text.
    pub description: String,
}

const HEADER: &[u8; 12] = b"tensor_file\0";

/// One field's entry in the file.
struct Field {
    name: String,
    dtype: u8,
    offset: u64,
    shape: Vec<u64>,
}

impl Field {
    fn elements(&self) -> u64 {
        self.shape.iter().product()
    }
}

/// Byte size of a type code, `None` for an unknown one.
fn type_size(dtype: u8) -> Option<u64> {
    Some(match dtype {
        1 | 2 => 1,
        3 | 4 | 9 => 2,
        5 | 6 | 10 => 4,
        7 | 8 | 11 => 8,
        _ => return None,
    })
}

const U8: u8 = 1;
const F32: u8 = 10;

/// A cursor over the file's header.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take(&mut self, n: usize, what: &str) -> Result<&[u8], FormatError> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len());
        let end =
            end.ok_or_else(|| FormatError::Truncated(format!("{what} at byte {}", self.at)))?;
        let s = &self.bytes[self.at..end];
        self.at = end;
        Ok(s)
    }
    fn u16(&mut self, what: &str) -> Result<u16, FormatError> {
        Ok(u16::from_le_bytes(self.take(2, what)?.try_into().unwrap()))
    }
    fn u32(&mut self, what: &str) -> Result<u32, FormatError> {
        Ok(u32::from_le_bytes(self.take(4, what)?.try_into().unwrap()))
    }
    fn u64(&mut self, what: &str) -> Result<u64, FormatError> {
        Ok(u64::from_le_bytes(self.take(8, what)?.try_into().unwrap()))
    }
}

/// The fields of a tensor file, their data checked to lie within it.
fn fields(bytes: &[u8]) -> Result<Vec<Field>, FormatError> {
    let mut r = Reader { bytes, at: 0 };
    if r.take(12, "header")? != HEADER {
        return Err(FormatError::BadHeader);
    }
    let v = r.take(2, "version")?;
    if v != [1, 0] {
        return Err(FormatError::Version(v[0], v[1]));
    }
    let n = r.u32("field count")?;
    let mut out = Vec::new();
    for i in 0..n {
        let len = r.u16(&format!("field {i}'s name length"))?;
        let name = String::from_utf8_lossy(r.take(len as usize, &format!("field {i}'s name"))?)
            .into_owned();
        let ndim = r.u16(&format!("field \"{name}\"'s rank"))?;
        let dtype = r.take(1, &format!("field \"{name}\"'s type"))?[0];
        let size = type_size(dtype).ok_or_else(|| FormatError::UnknownType(name.clone(), dtype))?;
        let offset = r.u64(&format!("field \"{name}\"'s offset"))?;
        let mut shape = Vec::new();
        for _ in 0..ndim {
            shape.push(r.u64(&format!("field \"{name}\"'s shape"))?);
        }
        // Every size is checked against the file before anything is allocated.
        let data = shape
            .iter()
            .try_fold(size, |a, &d| a.checked_mul(d))
            .and_then(|n| n.checked_add(offset))
            .filter(|&end| end <= bytes.len() as u64);
        if data.is_none() {
            return Err(FormatError::Truncated(format!(
                "field \"{name}\" (shape {shape:?} at byte {offset}) ends past the file's {} bytes",
                bytes.len()
            )));
        }
        out.push(Field {
            name,
            dtype,
            offset,
            shape,
        });
    }
    Ok(out)
}

fn shape_error(field: &'static str, why: impl Into<String>) -> FormatError {
    FormatError::Shape {
        field,
        why: why.into(),
    }
}

impl MeasuredTable {
    /// Reads and checks a tensor file's bytes.
    pub fn read(bytes: &[u8]) -> Result<Self, FormatError> {
        let fields = fields(bytes)?;
        let get = |name: &'static str, dtype: u8, rank: usize| -> Result<&Field, FormatError> {
            let f = fields
                .iter()
                .find(|f| f.name == name)
                .ok_or(FormatError::MissingField(name))?;
            if f.dtype != dtype {
                let t = if dtype == F32 { "float32" } else { "uint8" };
                return Err(shape_error(
                    name,
                    format!("type code {}, expected {t}", f.dtype),
                ));
            }
            if f.shape.len() != rank {
                return Err(shape_error(
                    name,
                    format!("rank {}, expected {rank}", f.shape.len()),
                ));
            }
            Ok(f)
        };
        let floats = |f: &Field| -> Vec<f32> {
            let start = f.offset as usize;
            let n = f.elements() as usize;
            bytes[start..start + 4 * n]
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
                .collect()
        };
        let raw = |f: &Field| -> &[u8] {
            let start = f.offset as usize;
            &bytes[start..start + f.elements() as usize]
        };
        let grid = |f: &Field| Grid {
            nx: f.shape[f.shape.len() - 1] as u32,
            ny: f.shape[f.shape.len() - 2] as u32,
            values: floats(f),
        };
        let theta_i = get("theta_i", F32, 1)?;
        let phi_i = get("phi_i", F32, 1)?;
        let wavelengths = get("wavelengths", F32, 1)?;
        let ndf = get("ndf", F32, 2)?;
        let sigma = get("sigma", F32, 2)?;
        let vndf = get("vndf", F32, 4)?;
        let luminance = get("luminance", F32, 4)?;
        let spectra = get("spectra", F32, 5)?;
        let description = get("description", U8, 1)?;
        let jacobian = get("jacobian", U8, 1)?;
        if jacobian.shape[0] != 1 {
            return Err(shape_error(
                "jacobian",
                format!("{} values, expected 1", jacobian.shape[0]),
            ));
        }
        // Sizes fit in u32 once the shapes agree (checked below; each is within the file).
        let too_big = |field: &'static str, f: &Field| {
            f.shape
                .iter()
                .any(|&d| d > u32::MAX as u64)
                .then(|| shape_error(field, "a dimension over 2^32"))
        };
        for (n, f) in [
            ("vndf", vndf),
            ("luminance", luminance),
            ("spectra", spectra),
        ] {
            if let Some(e) = too_big(n, f) {
                return Err(e);
            }
        }
        let table = Self {
            phi_i: floats(phi_i),
            theta_i: floats(theta_i),
            wavelengths: floats(wavelengths),
            ndf: grid(ndf),
            sigma: grid(sigma),
            vndf: grid(vndf),
            luminance: grid(luminance),
            spectra: grid(spectra),
            jacobian: raw(jacobian)[0] != 0,
            description: String::from_utf8_lossy(raw(description)).into_owned(),
        };
        // The leading dimensions, which `grid` folds into slices, must match the axes.
        let lead = |field: &'static str, f: &Field, want: &[usize]| {
            let got: Vec<u64> = f.shape[..want.len()].to_vec();
            let want: Vec<u64> = want.iter().map(|&w| w as u64).collect();
            if got != want {
                return Err(shape_error(
                    field,
                    format!(
                        "shape {:?}: leading dimensions {got:?}, expected {want:?}",
                        f.shape
                    ),
                ));
            }
            Ok(())
        };
        let (np, nt, nl) = (
            table.phi_i.len(),
            table.theta_i.len(),
            table.wavelengths.len(),
        );
        lead("vndf", vndf, &[np, nt])?;
        lead("luminance", luminance, &[np, nt])?;
        lead("spectra", spectra, &[np, nt, nl])?;
        table.check()?;
        Ok(table)
    }

    /// Checks what [`MeasuredTable::read`] checks of the values, on a table from any
    /// source (a decoded asset).
    pub fn check(&self) -> Result<(), FormatError> {
        let axis = |field: &'static str, v: &[f32]| {
            if v.is_empty() {
                return Err(shape_error(field, "no values"));
            }
            if v.iter().any(|x| !x.is_finite()) || v.windows(2).any(|w| w[1] <= w[0]) {
                return Err(FormatError::Values {
                    field,
                    why: "not finite and increasing".into(),
                });
            }
            Ok(())
        };
        axis("phi_i", &self.phi_i)?;
        axis("theta_i", &self.theta_i)?;
        axis("wavelengths", &self.wavelengths)?;
        let (np, nt, nl) = (self.phi_i.len(), self.theta_i.len(), self.wavelengths.len());
        let grid = |field: &'static str, g: &Grid, slices: usize| {
            if g.nx < 2 || g.ny < 2 {
                return Err(shape_error(
                    field,
                    format!("{}×{} grid, at least 2×2 needed", g.ny, g.nx),
                ));
            }
            let n = (g.nx as usize)
                .checked_mul(g.ny as usize)
                .and_then(|n| n.checked_mul(slices));
            if n != Some(g.values.len()) {
                return Err(shape_error(field, "values do not match the shape"));
            }
            if g.values.iter().any(|x| !x.is_finite()) {
                return Err(FormatError::Values {
                    field,
                    why: "values not finite".into(),
                });
            }
            Ok(())
        };
        grid("ndf", &self.ndf, 1)?;
        grid("sigma", &self.sigma, 1)?;
        grid("vndf", &self.vndf, np * nt)?;
        grid("luminance", &self.luminance, np * nt)?;
        grid("spectra", &self.spectra, np * nt * nl)?;
        let l = &self.luminance;
        if l.nx != l.ny {
            return Err(shape_error(
                "luminance",
                format!("{}×{} grid, not square", l.ny, l.nx),
            ));
        }
        if (self.spectra.nx, self.spectra.ny) != (l.nx, l.ny) {
            return Err(shape_error("spectra", "grid differs from luminance's"));
        }
        // f divides by σ and scales by D: a negative D or a σ that is not positive would
        // make it negative or infinite.
        if self.ndf.values.iter().any(|&x| x < 0.0) {
            return Err(FormatError::Values {
                field: "ndf",
                why: "negative values".into(),
            });
        }
        if self.sigma.values.iter().any(|&x| x <= 0.0) {
            return Err(FormatError::Values {
                field: "sigma",
                why: "values that are not positive".into(),
            });
        }
        for (field, g) in [("vndf", &self.vndf), ("luminance", &self.luminance)] {
            let n = (g.nx * g.ny) as usize;
            for s in g.values.chunks_exact(n) {
                if s.iter().any(|&x| x < 0.0) || s.iter().all(|&x| x == 0.0) {
                    return Err(FormatError::Values {
                        field,
                        why: "a slice with negative values or no mass cannot be sampled".into(),
                    });
                }
            }
        }
        if np > 2 {
            let span = self.phi_i[np - 1] - self.phi_i[0];
            let reduction = (std::f32::consts::TAU / span).round();
            if reduction != 1.0 {
                return Err(FormatError::Values {
                    field: "phi_i",
                    why: format!("symmetry reduction {reduction} (pbrt-v4 reads 1 only)"),
                });
            }
        }
        Ok(())
    }

    /// Whether the outgoing azimuth is not tabulated (pbrt-v4: at most two values).
    pub fn is_isotropic(&self) -> bool {
        self.phi_i.len() <= 2
    }

    /// Canonical bytes (postcard), the ones the asset id hashes.
    pub fn encode(&self) -> Vec<u8> {
        postcard::to_stdvec(self).expect("MeasuredTable always serialises")
    }

    /// Inverse of [`MeasuredTable::encode`], checked.
    pub fn decode(bytes: &[u8]) -> Result<Self, FormatError> {
        let t: Self =
            postcard::from_bytes(bytes).map_err(|e| FormatError::Encoding(e.to_string()))?;
        t.check()?;
        Ok(t)
    }

    /// The table as a tensor file (what [`MeasuredTable::read`] reads back): for tests
    /// and for writing synthetic tables.
    pub fn to_tensor_file(&self) -> Vec<u8> {
        let (np, nt, nl) = (
            self.phi_i.len() as u64,
            self.theta_i.len() as u64,
            self.wavelengths.len() as u64,
        );
        let g = |g: &Grid| [g.ny as u64, g.nx as u64];
        let f32s = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        let [vy, vx] = g(&self.vndf);
        let [ly, lx] = g(&self.luminance);
        let fields: Vec<(&str, u8, Vec<u64>, Vec<u8>)> = vec![
            (
                "description",
                U8,
                vec![self.description.len() as u64],
                self.description.as_bytes().to_vec(),
            ),
            ("jacobian", U8, vec![1], vec![self.jacobian as u8]),
            ("theta_i", F32, vec![nt], f32s(&self.theta_i)),
            ("phi_i", F32, vec![np], f32s(&self.phi_i)),
            ("wavelengths", F32, vec![nl], f32s(&self.wavelengths)),
            ("ndf", F32, g(&self.ndf).to_vec(), f32s(&self.ndf.values)),
            (
                "sigma",
                F32,
                g(&self.sigma).to_vec(),
                f32s(&self.sigma.values),
            ),
            ("vndf", F32, vec![np, nt, vy, vx], f32s(&self.vndf.values)),
            (
                "luminance",
                F32,
                vec![np, nt, ly, lx],
                f32s(&self.luminance.values),
            ),
            (
                "spectra",
                F32,
                vec![np, nt, nl, ly, lx],
                f32s(&self.spectra.values),
            ),
        ];
        let header_len: usize = 18
            + fields
                .iter()
                .map(|(n, _, s, _)| 2 + n.len() + 2 + 1 + 8 + 8 * s.len())
                .sum::<usize>();
        let mut out = Vec::new();
        out.extend_from_slice(HEADER);
        out.extend_from_slice(&[1, 0]);
        out.extend_from_slice(&(fields.len() as u32).to_le_bytes());
        let mut offset = header_len as u64;
        for (name, dtype, shape, data) in &fields {
            out.extend_from_slice(&(name.len() as u16).to_le_bytes());
            out.extend_from_slice(name.as_bytes());
            out.extend_from_slice(&(shape.len() as u16).to_le_bytes());
            out.push(*dtype);
            out.extend_from_slice(&offset.to_le_bytes());
            for d in shape {
                out.extend_from_slice(&d.to_le_bytes());
            }
            offset += data.len() as u64;
        }
        for (_, _, _, data) in &fields {
            out.extend_from_slice(data);
        }
        out
    }
}
