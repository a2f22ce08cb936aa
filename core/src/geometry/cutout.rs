//! Alpha cutouts in ray queries: which leaf lanes belong to a shape with a cutout, and
//! their one-by-one test.
//!
//! Owns pbrt-v4's `GeometricPrimitive` rule for a shape with `alpha`: a hit the cutout
//! does not keep is ignored and the ray goes on from it, past the surface, against the
//! same shape (a sphere's far side may still be hit and kept), for closest hits and
//! shadow rays alike. Whether a hit is kept is the [`HitFilter`]'s business (the scene
//! evaluates the alpha texture and hashes the ray); it must be a pure function of the ray
//! and the hit, so that queries stay deterministic. Without cutouts the [`Accel`] never
//! reaches this module: its queries are those it always ran.

use std::sync::Arc;

use glam::Vec3A;

use super::bvh::{ANALYTIC, Accel, Candidate};
use super::disk::DiskAccel;
use super::sphere::SphereAccel;
use super::triangle::{self, TriangleHit, WatertightRay};
use super::wide::LANES;
use super::{Ray, Shape, SurfaceHit, spawn_ray};

/// Decides whether a hit on a shape with an alpha cutout counts.
pub trait HitFilter: Send + Sync + std::fmt::Debug {
    /// Whether `hit`, found along `ray`, is kept (opaque there) rather than passed.
    fn keep(&self, ray: &Ray, hit: &SurfaceHit) -> bool;
}

/// Times a ray goes on through passed hits on one analytic shape: a sphere has two
/// crossings, a disk one; a few more only guard against rounding.
const MAX_PASSES: usize = 4;

/// The shapes with cutouts, as a lane mask per leaf block, and their filter.
#[derive(Clone, Debug)]
pub(super) struct Cutouts {
    /// Per leaf block: the lanes that hold a primitive of a shape with a cutout.
    block_lanes: Vec<u8>,
    filter: Arc<dyn HitFilter>,
}

impl Cutouts {
    /// Lanes of block `b` that hold a primitive of a shape with a cutout.
    #[inline(always)]
    pub(super) fn lanes(&self, b: u32) -> u32 {
        u32::from(self.block_lanes[b as usize])
    }
}

impl Accel {
    /// Gives the shapes `cut` (indices as given to [`Accel::build`]) an alpha cutout
    /// decided by `filter`. With no shape, the queries stay the plain ones.
    pub fn set_cutouts(&mut self, cut: &[bool], filter: Arc<dyn HitFilter>) {
        if !cut.iter().any(|&c| c) {
            self.cutouts = None;
            return;
        }
        let blocks = self.refs.len().div_ceil(LANES);
        let mut block_lanes = vec![0u8; blocks];
        for (slot, r) in self.refs.iter().enumerate() {
            if cut.get(r.shape as usize).copied().unwrap_or(false) {
                block_lanes[slot / LANES] |= 1 << (slot % LANES);
            }
        }
        self.cutouts = Some(Cutouts {
            block_lanes,
            filter,
        });
    }

    /// Whether any shape has a cutout (queries then test its lanes one by one).
    pub fn has_cutouts(&self) -> bool {
        self.cutouts.is_some()
    }

    /// The nearest kept hit below `t_max` among the lanes `lanes` (absolute slot bits
    /// from `base`) of shapes with cutouts; lowers `t_max` to it.
    #[inline(never)]
    pub(super) fn test_cut_lanes(
        &self,
        cut: &Cutouts,
        base: u32,
        lanes: u32,
        ray: &Ray,
        wr: &WatertightRay,
        t_max: &mut f32,
    ) -> Option<(u32, Candidate)> {
        let mut best = None;
        let mut m = lanes;
        while m != 0 {
            let lane = m.trailing_zeros();
            m &= m - 1;
            let slot = base + lane;
            let r = self.refs[slot as usize];
            let found = if r.prim & ANALYTIC == 0 {
                let [a, b, c] = self.blocks[(slot / LANES as u32) as usize].get(lane as usize);
                wr.intersect(a, b, c, *t_max)
                    .map(Candidate::Triangle)
                    .filter(|c| cut.filter.keep(ray, &self.surface_hit(slot, c)))
            } else {
                self.analytic_kept(cut, slot, ray, *t_max)
            };
            if let Some(c) = found {
                *t_max = c.t();
                best = Some((slot, c));
            }
        }
        best
    }

    /// The first hit on the analytic shape of `slot` below `t_max` that the cutout
    /// keeps: after a passed hit the ray goes on from it (pbrt-v4 spawns a new ray there
    /// and adds the two segments' t).
    fn analytic_kept(&self, cut: &Cutouts, slot: u32, ray: &Ray, t_max: f32) -> Option<Candidate> {
        let prim = self.refs[slot as usize].prim;
        let mut r = *ray;
        let mut t0 = 0.0f32;
        for _ in 0..MAX_PASSES {
            let (t, p) = self.analytic_t(prim, &r, t_max - t0)?;
            let c = Candidate::Analytic(t0 + t, p);
            let hit = self.surface_hit(slot, &c);
            if cut.filter.keep(&r, &hit) {
                return Some(c);
            }
            t0 += t;
            r = spawn_ray(hit.p, hit.p_error, hit.n, ray.d);
        }
        None
    }
}

impl Accel {
    /// The hit data at the point `p` on triangle `prim` of shape `shape` (or on the
    /// analytic shape `shape`): what a light sample needs to read a texture there.
    /// `None` if the shape does not exist.
    pub fn hit_at(&self, shape: u32, prim: u32, p: Vec3A) -> Option<SurfaceHit> {
        Some(match self.shapes().get(shape as usize)? {
            Shape::Mesh(mesh) => {
                if prim >= mesh.triangle_count() {
                    return None;
                }
                let [p0, p1, p2] = mesh.triangle(prim);
                let area = (p1 - p0).cross(p2 - p0).length();
                let b = if area > 0.0 {
                    let b0 = (p1 - p).cross(p2 - p).length() / area;
                    let b1 = (p2 - p).cross(p0 - p).length() / area;
                    let b0 = b0.clamp(0.0, 1.0);
                    let b1 = b1.clamp(0.0, 1.0 - b0);
                    [b0, b1, 1.0 - b0 - b1]
                } else {
                    [1.0 / 3.0; 3]
                };
                triangle::surface_hit(mesh, shape, prim, &TriangleHit { t: 0.0, b })
            }
            Shape::Sphere(s) => {
                let p_obj = s.world_from_object.inverse().transform_point3(p.into());
                SphereAccel::new(s).surface_hit(0.0, p_obj.as_dvec3(), shape)
            }
            Shape::Disk(d) => {
                let p_obj = d.world_from_object.inverse().transform_point3(p.into());
                DiskAccel::new(d).surface_hit(0.0, p_obj.as_dvec3(), shape)
            }
            Shape::Quadric(q) => super::quadric::QuadricAccel::new(q).hit_at(p, shape),
            Shape::Bilinear(m) => {
                if prim >= m.patch_count() {
                    return None;
                }
                super::bilinear::hit_at(m, shape, prim, p)
            }
        })
    }
}
