//! Geometry: rays, shapes in world space, ray–shape intersection and the BVH.
//!
//! Owns everything a ray query needs: watertight triangles, analytic spheres and disks,
//! the acceleration structure, and robust spawning of secondary rays (pbrt-v4's
//! floating-point error bounds). It must not know about materials, lights or films;
//! a hit names its shape by index and the caller looks the rest up.

//!
//! # Layout
//! - [`triangle`]: Woop–Benthin–Wald watertight ray–triangle test (one triangle, or four
//!   in SoA at once) and triangle hits.
//! - [`sphere`], [`disk`]: analytic quadrics, intersected in object space.
//! - [`quadric`]: partial spheres and disks, cylinders; [`bilinear`]: bilinear patches.
//! - [`transform`]: object ↔ world with pbrt-v4's error bounds.
//! - [`bvh`]: [`Accel`], one 8-wide BVH over every primitive, and its traversal; `wide`
//!   collapses obvhs' binary tree into it, `node` holds the wide node and the ray–node
//!   tests (portable, AVX2), `stack` the spilling stack, `huge` the huge-page hint for
//!   the node and leaf arrays.
//! - [`spawn`]: [`offset_ray_origin`], [`spawn_ray`], [`spawn_ray_between`].
//! - [`cutout`]: alpha cutouts in the queries (a [`HitFilter`] says which hits count).
//! - [`partials`]: a hit's shading partial derivatives, for bump and normal mapping.

use glam::{Mat4, Vec2, Vec3A};

pub mod bilinear;
pub mod bvh;
pub mod cutout;
pub mod disk;
mod huge;
mod node;
pub mod partials;
pub mod quadric;
pub mod spawn;
pub mod sphere;
mod stack;
pub mod transform;
pub mod triangle;
mod wide;

#[cfg(test)]
mod test_rng {
    //! The geometry tests' deterministic generator (a 64-bit LCG).
    use glam::Vec3A;

    pub(crate) struct Rng(pub(crate) u64);

    impl Rng {
        /// Uniform in [0, 1).
        pub(crate) fn f(&mut self) -> f32 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 40) as f32 / (1u64 << 24) as f32
        }

        /// Uniform in [0, 1)³.
        pub(crate) fn v(&mut self) -> Vec3A {
            Vec3A::new(self.f(), self.f(), self.f())
        }
    }
}

pub use bilinear::BilinearMesh;
pub use bvh::Accel;
pub use cutout::HitFilter;
pub use quadric::QuadricShape;
pub use spawn::{offset_ray_origin, spawn_ray, spawn_ray_between};

/// pbrt's γ(n) = nε / (1 − nε), ε = 2⁻²⁴: the bound on relative error after n roundings.
#[inline]
pub fn gamma(n: i32) -> f32 {
    let e = n as f32 * (f32::EPSILON * 0.5);
    e / (1.0 - e)
}

/// A ray `o + t·d`. `d` need not be normalised.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    /// Origin.
    pub o: Vec3A,
    /// Direction.
    pub d: Vec3A,
}

impl Ray {
    /// The point at parameter `t`.
    #[inline]
    pub fn at(&self, t: f32) -> Vec3A {
        self.o + self.d * t
    }
}

/// A world-space triangle mesh (already transformed from object space).
#[derive(Clone, Debug, Default)]
pub struct TriangleMesh {
    /// World-space positions.
    pub positions: Vec<Vec3A>,
    /// World-space per-vertex shading normals, or empty.
    pub normals: Vec<Vec3A>,
    /// Per-vertex uvs, or empty.
    pub uvs: Vec<Vec2>,
    /// Three indices per triangle.
    pub indices: Vec<u32>,
    /// `ReverseOrientation` XOR "the object→world transform swaps handedness": flips the
    /// geometric normal when the mesh has no shading normals (pbrt-v4's rule).
    pub flip_normals: bool,
}

/// A sphere about the object-space origin.
#[derive(Clone, Debug)]
pub struct Sphere {
    /// Object → world.
    pub world_from_object: Mat4,
    /// Radius.
    pub radius: f32,
    /// `ReverseOrientation` XOR handedness swap: normals point inwards.
    pub flip_normals: bool,
}

/// A disk (annulus) in the object-space plane z = height, facing +z.
#[derive(Clone, Debug)]
pub struct Disk {
    /// Object → world.
    pub world_from_object: Mat4,
    /// z of the disk plane.
    pub height: f32,
    /// Outer radius.
    pub radius: f32,
    /// Inner radius.
    pub inner_radius: f32,
    /// `ReverseOrientation` XOR handedness swap: the normal is −z.
    pub flip_normals: bool,
}

impl TriangleMesh {
    /// World-space corners of triangle `i`. Panics if `i >= triangle_count()`.
    #[inline]
    pub fn triangle(&self, i: u32) -> [Vec3A; 3] {
        let k = 3 * i as usize;
        let idx = &self.indices[k..k + 3];
        [
            self.positions[idx[0] as usize],
            self.positions[idx[1] as usize],
            self.positions[idx[2] as usize],
        ]
    }

    /// Number of triangles.
    #[inline]
    pub fn triangle_count(&self) -> u32 {
        (self.indices.len() / 3) as u32
    }
}

/// Closed set of shapes.
#[derive(Clone, Debug)]
pub enum Shape {
    /// Triangles.
    Mesh(TriangleMesh),
    /// Analytic sphere.
    Sphere(Sphere),
    /// Analytic disk.
    Disk(Disk),
    /// Partial sphere or disk, or cylinder.
    Quadric(QuadricShape),
    /// Bilinear patches.
    Bilinear(BilinearMesh),
}

/// Where a ray met a surface, with what the shading code needs.
#[derive(Clone, Copy, Debug)]
pub struct SurfaceHit {
    /// Ray parameter of the hit.
    pub t: f32,
    /// World-space hit point.
    pub p: Vec3A,
    /// Conservative bound on the absolute floating-point error of `p`, per axis.
    pub p_error: Vec3A,
    /// Unit geometric normal, oriented by pbrt-v4's rule (towards the shading normal if
    /// there is one, else by `flip_normals`); *not* flipped towards the ray.
    pub n: Vec3A,
    /// Unit shading normal (interpolated, or `n`), in the same hemisphere as `n`.
    pub ns: Vec3A,
    /// Surface parameterisation (mesh uvs, or the shape's own (u, v)).
    pub uv: Vec2,
    /// ∂p/∂u, for orienting anisotropic BSDFs; orthogonal-ish to `n`, never zero.
    pub dpdu: Vec3A,
    /// Index of the shape in the list given to [`Accel::build`].
    pub shape: u32,
    /// Triangle or patch index within the mesh (0 for analytic shapes).
    pub prim: u32,
}
