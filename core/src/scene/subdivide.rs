//! pbrt-v4's `loopsubdiv`: Loop subdivision of a triangle mesh to `levels`, then every
//! vertex pushed to its limit position with its limit normal, as a [`MeshData`] of
//! triangles (no uvs), built where the scene is built.
//!
//! Owns the topology (one-rings in pbrt-v4's order: clockwise about the face winding
//! inside, anticlockwise from the boundary edge on it, which fixes the sign of the
//! normals), the even/odd vertex rules (Loop's β, 1/16 at regular vertices, 1/8 on the
//! boundary), the limit masks and tangents, and the bound on the result's size. A mesh
//! that is not a 2-manifold with consistently wound faces is refused with the reason.
//! It must not transform or shade: the result is an object-space mesh like any other.

use std::collections::HashMap;
use std::f64::consts::PI;

use glam::{DVec3, Vec3};

use crate::description::MeshData;

/// The most triangles a subdivision may make: larger `levels` are refused.
pub const MAX_TRIANGLES: u64 = 1 << 24;

/// Triangles `levels` subdivisions make of `faces` triangles (saturating).
pub fn triangles_after(faces: u64, levels: u32) -> u64 {
    faces.saturating_mul(4u64.saturating_pow(levels))
}

/// Loop's β for an interior vertex of valence `n`.
fn beta(n: usize) -> f64 {
    if n == 3 {
        3.0 / 16.0
    } else {
        3.0 / (8.0 * n as f64)
    }
}

/// The limit mask's weight of each ring vertex at an interior vertex of valence `n`.
fn loop_gamma(n: usize) -> f64 {
    1.0 / (n as f64 + 3.0 / (8.0 * beta(n)))
}

/// One level's mesh with its one-rings.
struct Level {
    p: Vec<DVec3>,
    faces: Vec<[u32; 3]>,
    /// Per vertex: its one-ring (pbrt-v4's order) and whether it lies on the boundary.
    rings: Vec<(Vec<u32>, bool)>,
    /// Directed edge (a, b) → the face that holds it.
    edges: HashMap<(u32, u32), u32>,
}

impl Level {
    fn new(p: Vec<DVec3>, faces: Vec<[u32; 3]>) -> Result<Self, String> {
        let mut edges = HashMap::with_capacity(faces.len() * 3);
        for (fi, f) in faces.iter().enumerate() {
            if f[0] == f[1] || f[1] == f[2] || f[2] == f[0] {
                return Err(format!("face {fi} repeats a vertex"));
            }
            for k in 0..3 {
                if edges.insert((f[k], f[(k + 1) % 3]), fi as u32).is_some() {
                    return Err(format!(
                        "edge {}–{} is used twice in the same direction (not a consistently wound 2-manifold)",
                        f[k],
                        f[(k + 1) % 3]
                    ));
                }
            }
        }
        // Per vertex, from each incident face (v, x, y): x → y around v.
        let mut fan: Vec<Vec<(u32, u32)>> = vec![Vec::new(); p.len()];
        for f in &faces {
            for k in 0..3 {
                fan[f[k] as usize].push((f[(k + 1) % 3], f[(k + 2) % 3]));
            }
        }
        let mut rings = Vec::with_capacity(p.len());
        for (v, pairs) in fan.iter().enumerate() {
            if pairs.is_empty() {
                rings.push((Vec::new(), false));
                continue;
            }
            let v = v as u32;
            // A boundary vertex has a face whose edge (v, x) has no twin.
            let start = pairs.iter().find(|(x, _)| !edges.contains_key(&(*x, v)));
            let ring = match start {
                None => {
                    // Interior: ring[j + 1] is the x of the face whose y is ring[j].
                    let next: HashMap<u32, u32> = pairs.iter().map(|&(x, y)| (y, x)).collect();
                    let mut ring = vec![pairs[0].0];
                    while ring.len() < pairs.len() {
                        let n = next[ring.last().expect("non-empty")];
                        ring.push(n);
                    }
                    if next[ring.last().expect("non-empty")] != ring[0] {
                        return Err(format!("the faces round vertex {v} do not form one fan"));
                    }
                    (ring, false)
                }
                Some(&(x0, _)) => {
                    let next: HashMap<u32, u32> = pairs.iter().copied().collect();
                    let mut ring = vec![x0];
                    while let Some(&n) = next.get(ring.last().expect("non-empty")) {
                        ring.push(n);
                        if ring.len() > pairs.len() + 1 {
                            break;
                        }
                    }
                    (ring, true)
                }
            };
            let faces_seen = if ring.1 {
                ring.0.len() - 1
            } else {
                ring.0.len()
            };
            if faces_seen != pairs.len() {
                return Err(format!("the faces round vertex {v} do not form one fan"));
            }
            rings.push(ring);
        }
        Ok(Self {
            p,
            faces,
            rings,
            edges,
        })
    }

    fn ring_sum(&self, v: usize) -> DVec3 {
        self.rings[v].0.iter().map(|&r| self.p[r as usize]).sum()
    }

    /// The boundary rule: (1 − 2w) v + w (first + last of the ring).
    fn boundary(&self, v: usize, w: f64) -> DVec3 {
        let ring = &self.rings[v].0;
        (1.0 - 2.0 * w) * self.p[v]
            + w * (self.p[ring[0] as usize] + self.p[*ring.last().expect("non-empty") as usize])
    }

    fn one_ring(&self, v: usize, w: f64) -> DVec3 {
        let n = self.rings[v].0.len() as f64;
        (1.0 - n * w) * self.p[v] + w * self.ring_sum(v)
    }

    /// One subdivision step.
    fn subdivide(&self) -> Result<Level, String> {
        let nv = self.p.len();
        let mut p: Vec<DVec3> = (0..nv)
            .map(|v| {
                let (ring, boundary) = &self.rings[v];
                if ring.is_empty() {
                    self.p[v]
                } else if *boundary {
                    self.boundary(v, 1.0 / 8.0)
                } else if ring.len() == 6 {
                    self.one_ring(v, 1.0 / 16.0)
                } else {
                    self.one_ring(v, beta(ring.len()))
                }
            })
            .collect();
        let mut edge_vertex: HashMap<(u32, u32), u32> = HashMap::new();
        let mut faces = Vec::with_capacity(self.faces.len() * 4);
        for f in &self.faces {
            let mut e = [0u32; 3];
            for k in 0..3 {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                let key = (a.min(b), a.max(b));
                e[k] = *edge_vertex.entry(key).or_insert_with(|| {
                    let (pa, pb) = (self.p[a as usize], self.p[b as usize]);
                    let q = match self.edges.get(&(b, a)) {
                        None => 0.5 * (pa + pb),
                        Some(&twin) => {
                            let c = f[(k + 2) % 3];
                            let t = self.faces[twin as usize];
                            let d = t.iter().copied().find(|&x| x != a && x != b).unwrap_or(c);
                            0.375 * (pa + pb) + 0.125 * (self.p[c as usize] + self.p[d as usize])
                        }
                    };
                    p.push(q);
                    (p.len() - 1) as u32
                });
            }
            let [v0, v1, v2] = *f;
            faces.push([v0, e[0], e[2]]);
            faces.push([e[0], v1, e[1]]);
            faces.push([e[2], e[1], v2]);
            faces.push([e[0], e[1], e[2]]);
        }
        Level::new(p, faces)
    }

    /// Limit position and normal of vertex `v`.
    fn limit(&self, v: usize) -> (DVec3, DVec3) {
        let (ring, boundary) = &self.rings[v];
        if ring.is_empty() {
            return (self.p[v], DVec3::ZERO);
        }
        let n = ring.len();
        let rp = |j: usize| self.p[ring[j] as usize];
        let pos = if *boundary {
            self.boundary(v, 1.0 / 5.0)
        } else {
            self.one_ring(v, loop_gamma(n))
        };
        let (s, t) = if !*boundary {
            let mut s = DVec3::ZERO;
            let mut t = DVec3::ZERO;
            for j in 0..n {
                let a = 2.0 * PI * j as f64 / n as f64;
                s += a.cos() * rp(j);
                t += a.sin() * rp(j);
            }
            (s, t)
        } else {
            let s = rp(n - 1) - rp(0);
            let pv = self.p[v];
            let t = match n {
                2 => rp(0) + rp(1) - 2.0 * pv,
                3 => rp(1) - pv,
                4 => -rp(0) + 2.0 * rp(1) + 2.0 * rp(2) - rp(3) - 2.0 * pv,
                _ => {
                    let theta = PI / (n - 1) as f64;
                    let mut t = theta.sin() * (rp(0) + rp(n - 1));
                    for k in 1..n - 1 {
                        t += (2.0 * theta.cos() - 2.0) * (k as f64 * theta).sin() * rp(k);
                    }
                    -t
                }
            };
            (s, t)
        };
        (pos, s.cross(t))
    }
}

/// The limit surface of the control mesh `control` (triangles) after `levels` Loop
/// subdivisions, as a mesh with limit positions and normals.
pub fn loop_subdivide(control: &MeshData, levels: u32) -> Result<MeshData, String> {
    let tris = triangles_after(control.triangle_count() as u64, levels);
    if tris > MAX_TRIANGLES {
        return Err(format!(
            "{levels} levels would make {tris} triangles, more than the {MAX_TRIANGLES} allowed"
        ));
    }
    let faces = control
        .indices
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    let p = control.positions.iter().map(|p| p.as_dvec3()).collect();
    let mut level = Level::new(p, faces)?;
    for _ in 0..levels {
        level = level.subdivide()?;
    }
    let (positions, normals): (Vec<Vec3>, Vec<Vec3>) = (0..level.p.len())
        .map(|v| {
            let (p, n) = level.limit(v);
            (p.as_vec3(), n.normalize_or_zero().as_vec3())
        })
        .unzip();
    // A vertex no face uses keeps a zero normal; pbrt-v4 would give it one, but it is
    // never seen. Zero normals elsewhere (a degenerate ring) fall back to flat shading.
    let normals = if normals
        .iter()
        .enumerate()
        .all(|(v, n)| *n != Vec3::ZERO || level.rings[v].0.is_empty())
    {
        normals
            .into_iter()
            .map(|n| if n == Vec3::ZERO { Vec3::Z } else { n })
            .collect()
    } else {
        Vec::new()
    };
    Ok(MeshData {
        positions,
        normals,
        uvs: Vec::new(),
        indices: level.faces.into_iter().flatten().collect(),
    })
}

#[cfg(test)]
#[path = "subdivide_tests.rs"]
mod tests;
