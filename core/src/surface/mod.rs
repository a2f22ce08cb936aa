//! Surface detail that pbrt-v4 applies around materials: alpha cutouts ([`alpha`]) and
//! bump and normal mapping ([`bump`]).
//!
//! Owns deciding, from textures, whether a hit counts (a cutout) and what the shading
//! normal is (a bump or normal map), both as pure functions of the hit and the ray, so
//! that a render stays a pure function of its samples. It must not trace rays (the
//! [`crate::geometry`] queries call the cutout test) nor build BSDFs
//! ([`crate::material`] does, from the normal given here).

pub mod alpha;
pub mod bump;
