//! One photon as it is stored and sent: the paper's {x, y, z, R, G, B, nx, ny, nz} in
//! 20 bytes, a 21st for its bounces, and the batch and map encodings built from it.
//!
//! Owns the compact form and its error: position as three f32, power as shared-exponent
//! RGB (Ward's RGBE, rounded: each channel within 2⁻⁸ of the largest), the incident
//! direction octahedrally mapped to 15 + 15 bits (within 1.5e-4 rad), a flag in a spare
//! bit, and the number of scattering events between the light and the landing (which
//! `"causticpath"` needs to bound a whole path by `maxdepth`). A photon is made compact
//! when it is shot, on whatever machine, so a local render and the farm's see the same
//! values. It must not trace rays or build maps.

use glam::{Vec2, Vec3, Vec3A};
use thiserror::Error;

use crate::description::Rgb;

/// Bytes of one photon on the wire and in a map asset.
pub const PHOTON_BYTES: usize = 21;

/// Flag: the photon's path met only specular surfaces since the light (Jensen's caustic map).
const CAUSTIC: u32 = 1 << 30;
/// Bits per octahedral coordinate.
const OCT_BITS: u32 = 15;
const OCT_MAX: f32 = ((1 << OCT_BITS) - 1) as f32;

/// A photon landed on a non-specular surface: where, with what power, from where.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Photon {
    /// World (rendering-space) position, as f32 bits.
    p: [u32; 3],
    /// Power, shared-exponent RGB (see [`encode_rgbe`]).
    power: u32,
    /// Octahedral direction towards where the photon came from (bits 0–29) and the flag.
    dir: u32,
    /// Scattering events between the light and here (saturating).
    bounces: u8,
}

impl Photon {
    /// Packs a photon: `wi` (unit) points back along the photon's path, which scattered
    /// `bounces` times since the light (0: direct light).
    pub fn new(p: Vec3A, power: Rgb, wi: Vec3A, caustic: bool, bounces: u32) -> Self {
        let mut dir = encode_oct(wi);
        if caustic {
            dir |= CAUSTIC;
        }
        Self {
            p: [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()],
            power: encode_rgbe(power),
            dir,
            bounces: bounces.min(u8::MAX as u32) as u8,
        }
    }

    /// Position.
    pub fn position(&self) -> Vec3A {
        Vec3A::new(
            f32::from_bits(self.p[0]),
            f32::from_bits(self.p[1]),
            f32::from_bits(self.p[2]),
        )
    }

    /// Power (decoded).
    pub fn power(&self) -> Rgb {
        decode_rgbe(self.power)
    }

    /// Unit direction back towards where the photon came from (decoded).
    pub fn wi(&self) -> Vec3A {
        decode_oct(self.dir & !CAUSTIC)
    }

    /// Only specular surfaces lie between it and its light.
    pub fn is_caustic(&self) -> bool {
        self.dir & CAUSTIC != 0
    }

    /// First surface hit after the light.
    pub fn is_direct(&self) -> bool {
        self.bounces == 0
    }

    /// Scattering events between the light and here (255 means at least 255).
    pub fn bounces(&self) -> u32 {
        self.bounces as u32
    }

    /// Appends the 21-byte little-endian form.
    pub fn write(&self, out: &mut Vec<u8>) {
        for w in [self.p[0], self.p[1], self.p[2], self.power, self.dir] {
            out.extend_from_slice(&w.to_le_bytes());
        }
        out.push(self.bounces);
    }

    /// Reads the 21-byte form.
    pub fn read(b: &[u8; PHOTON_BYTES]) -> Self {
        let w = |i: usize| u32::from_le_bytes([b[4 * i], b[4 * i + 1], b[4 * i + 2], b[4 * i + 3]]);
        Self {
            p: [w(0), w(1), w(2)],
            power: w(3),
            dir: w(4),
            bounces: b[20],
        }
    }
}

/// Why photon bytes could not be read.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum PhotonDecodeError {
    /// Not a photon map (wrong magic or version).
    #[error("not a rayfarm photon map (bad magic or version)")]
    BadHeader,
    /// The byte count does not match the photon count in the header.
    #[error("photon map of {count} photons should be {expected} bytes, found {found}")]
    BadLength {
        /// Photons the header announces.
        count: u64,
        /// Bytes they take with the header.
        expected: u64,
        /// Bytes found.
        found: u64,
    },
    /// A photon's position is not finite.
    #[error("photon {0} has a non-finite position")]
    BadPhoton(u64),
}

const MAGIC: &[u8; 4] = b"RFPM";
const VERSION: u8 = 2;
const HEADER: usize = 4 + 1 + 4 + 8;

/// A merged pass's photons as an asset: magic, version, pass, count, then the photons in
/// photon-index order. Its blake3 hash is the map's id.
pub fn encode_photons(pass: u32, photons: &[Photon]) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER + photons.len() * PHOTON_BYTES);
    out.extend_from_slice(MAGIC);
    out.push(VERSION);
    out.extend_from_slice(&pass.to_le_bytes());
    out.extend_from_slice(&(photons.len() as u64).to_le_bytes());
    for ph in photons {
        ph.write(&mut out);
    }
    out
}

/// Inverse of [`encode_photons`]: (pass, photons).
pub fn decode_photons(bytes: &[u8]) -> Result<(u32, Vec<Photon>), PhotonDecodeError> {
    if bytes.len() < HEADER || &bytes[..4] != MAGIC || bytes[4] != VERSION {
        return Err(PhotonDecodeError::BadHeader);
    }
    let pass = u32::from_le_bytes(bytes[5..9].try_into().expect("4 bytes"));
    let count = u64::from_le_bytes(bytes[9..17].try_into().expect("8 bytes"));
    let expected = (HEADER as u64).saturating_add(count.saturating_mul(PHOTON_BYTES as u64));
    if expected != bytes.len() as u64 {
        return Err(PhotonDecodeError::BadLength {
            count,
            expected,
            found: bytes.len() as u64,
        });
    }
    let photons: Vec<Photon> = bytes[HEADER..]
        .chunks_exact(PHOTON_BYTES)
        .map(|c| Photon::read(c.try_into().expect("exact chunk")))
        .collect();
    if let Some(i) = photons.iter().position(|p| !p.position().is_finite()) {
        return Err(PhotonDecodeError::BadPhoton(i as u64));
    }
    Ok((pass, photons))
}

/// Ward's RGBE with rounding: a shared exponent byte and three 8-bit mantissas.
/// Negative and non-finite channels become 0.
pub fn encode_rgbe(c: Rgb) -> u32 {
    let c = c.map(|v| if v.is_finite() && v > 0.0 { v } else { 0.0 });
    let m = c.max_element();
    if m < 1e-32 {
        return 0;
    }
    // m = f · 2^e with f in [0.5, 1).
    let mut e = m.log2().floor() as i32 + 1;
    let mut scale = (2.0f32).powi(8 - e);
    if (m * scale).round() > 255.0 {
        e += 1;
        scale *= 0.5;
    }
    let e = e.clamp(-127, 127);
    let q = |v: f32| ((v * scale).round() as u32).min(255);
    q(c.x) | q(c.y) << 8 | q(c.z) << 16 | ((e + 128) as u32) << 24
}

/// Inverse of [`encode_rgbe`].
pub fn decode_rgbe(v: u32) -> Rgb {
    let e = (v >> 24) as i32 - 128;
    if v >> 24 == 0 {
        return Rgb::ZERO;
    }
    let scale = (2.0f32).powi(e - 8);
    Vec3::new(
        (v & 255) as f32,
        ((v >> 8) & 255) as f32,
        ((v >> 16) & 255) as f32,
    ) * scale
}

/// Octahedral map of a unit vector to two 15-bit integers (bits 0–14 and 15–29).
pub fn encode_oct(w: Vec3A) -> u32 {
    let l1 = w.x.abs() + w.y.abs() + w.z.abs();
    if l1.is_nan() || l1 <= 0.0 || !l1.is_finite() {
        return encode_oct(Vec3A::Z);
    }
    let mut p = Vec2::new(w.x, w.y) / l1;
    if w.z < 0.0 {
        p = Vec2::new((1.0 - p.y.abs()) * sign(p.x), (1.0 - p.x.abs()) * sign(p.y));
    }
    let q = |v: f32| (((v.clamp(-1.0, 1.0) + 1.0) * 0.5 * OCT_MAX).round()) as u32;
    q(p.x) | q(p.y) << OCT_BITS
}

/// Inverse of [`encode_oct`] (unit length).
pub fn decode_oct(v: u32) -> Vec3A {
    let mask = (1 << OCT_BITS) - 1;
    let f = |b: u32| (b & mask) as f32 / OCT_MAX * 2.0 - 1.0;
    let (x, y) = (f(v), f(v >> OCT_BITS));
    let z = 1.0 - x.abs() - y.abs();
    let (x, y) = if z < 0.0 {
        ((1.0 - y.abs()) * sign(x), (1.0 - x.abs()) * sign(y))
    } else {
        (x, y)
    };
    Vec3A::new(x, y, z).normalize()
}

fn sign(v: f32) -> f32 {
    if v >= 0.0 { 1.0 } else { -1.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic uniform numbers for the tests.
    struct Rng(u64);
    impl Rng {
        fn f(&mut self) -> f32 {
            self.0 += 1;
            (crate::sampler::mix64(self.0) >> 40) as f32 / (1u64 << 24) as f32
        }
    }

    #[test]
    fn rgbe_keeps_each_channel_within_a_256th_of_the_largest() {
        let mut rng = Rng(5);
        let mut worst = 0.0f32;
        for i in 0..10_000 {
            let scale = (2.0f32).powi((i % 60) - 30);
            let c = Vec3::new(rng.f(), rng.f(), rng.f()) * scale;
            let d = decode_rgbe(encode_rgbe(c));
            worst = worst.max(((d - c).abs() / c.max_element()).max_element());
        }
        // Measured 3.88e-3: half a step of an 8-bit mantissa in [128, 256).
        assert!(worst <= 1.0 / 256.0 + 1e-6, "{worst}");
        assert_eq!(decode_rgbe(encode_rgbe(Rgb::ZERO)), Rgb::ZERO);
        assert_eq!(
            decode_rgbe(encode_rgbe(Vec3::new(-1.0, f32::NAN, 0.0))),
            Rgb::ZERO
        );
        let big = Vec3::new(3.0e6, 1.0e6, 0.0);
        assert!((decode_rgbe(encode_rgbe(big)) - big).abs().max_element() < 3.0e6 / 500.0);
    }

    #[test]
    fn octahedral_directions_come_back_within_one_and_a_half_ten_thousandths_of_a_radian() {
        let mut rng = Rng(9);
        let mut worst = 0.0f32;
        for _ in 0..20_000 {
            let w = crate::light::uniform_sphere(Vec2::new(rng.f(), rng.f()));
            let d = decode_oct(encode_oct(w));
            worst = worst.max(w.cross(d).length().asin());
        }
        // Measured 1.26e-4 rad.
        assert!(worst < 1.5e-4, "{worst}");
        for axis in [
            Vec3A::X,
            -Vec3A::X,
            Vec3A::Y,
            -Vec3A::Y,
            Vec3A::Z,
            -Vec3A::Z,
        ] {
            assert!(decode_oct(encode_oct(axis)).dot(axis) > 0.999_999);
        }
    }

    #[test]
    fn photons_round_trip_through_twenty_one_bytes_with_their_flag_and_bounces() {
        let a = Photon::new(
            Vec3A::new(0.5, -1.25, 3.0),
            Vec3::new(1.0, 2.0, 0.5),
            Vec3A::new(0.0, 0.6, -0.8),
            true,
            3,
        );
        let b = Photon::new(Vec3A::ZERO, Vec3::ONE, Vec3A::Z, false, 0);
        let bytes = encode_photons(7, &[a, b]);
        assert_eq!(bytes.len(), HEADER + 2 * PHOTON_BYTES);
        let (pass, back) = decode_photons(&bytes).unwrap();
        assert_eq!((pass, back.as_slice()), (7, [a, b].as_slice()));
        assert!(back[0].is_caustic() && !back[0].is_direct());
        assert!(!back[1].is_caustic() && back[1].is_direct());
        assert_eq!((back[0].bounces(), back[1].bounces()), (3, 0));
        assert_eq!(
            Photon::new(Vec3A::ZERO, Vec3::ONE, Vec3A::Z, true, 1000).bounces(),
            255
        );
        assert_eq!(back[0].position(), Vec3A::new(0.5, -1.25, 3.0));
        assert!((back[0].wi() - Vec3A::new(0.0, 0.6, -0.8)).length() < 1e-4);
        assert!(matches!(
            decode_photons(&bytes[..bytes.len() - 1]),
            Err(PhotonDecodeError::BadLength { .. })
        ));
        assert_eq!(decode_photons(b"RFPX"), Err(PhotonDecodeError::BadHeader));
    }
}
