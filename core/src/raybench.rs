//! Ray-throughput benchmark: reads `gen_mesh.py`'s mesh and ray files, traces them.
//!
//! Owns the three little-endian file formats of `shared/bench` (mesh, rays, and the hit
//! files `embree_bench.py` writes), the timed trace loop, and the comparison with
//! another tracer's hits. Decoders check sizes before allocating and name the file in
//! their errors. It prints nothing: the `rayfarm bench rays` command formats the report.

use std::path::{Path, PathBuf};
use std::time::Instant;

use glam::Vec3A;
use serde::Serialize;

use crate::geometry::{Accel, Ray, Shape, TriangleMesh};

/// A benchmark file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file's bytes do not follow its format.
    #[error("{path}: {what}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the field.
        what: String,
    },
}

/// Little-endian reader over a byte slice that reports short reads by field name.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize, field: &str) -> Result<&'a [u8], String> {
        let end = self
            .at
            .checked_add(n)
            .filter(|&e| e <= self.bytes.len())
            .ok_or_else(|| {
                format!(
                    "truncated at byte {} reading {field} ({n} bytes wanted, {} left)",
                    self.at,
                    self.bytes.len() - self.at
                )
            })?;
        let s = &self.bytes[self.at..end];
        self.at = end;
        Ok(s)
    }

    fn u32(&mut self, field: &str) -> Result<u32, String> {
        Ok(u32::from_le_bytes(
            self.take(4, field)?.try_into().expect("4 bytes"),
        ))
    }

    /// `count` 4-byte words, after checking they are all there.
    fn words(
        &mut self,
        count: usize,
        field: &str,
    ) -> Result<impl Iterator<Item = [u8; 4]> + 'a, String> {
        let n = count
            .checked_mul(4)
            .ok_or_else(|| format!("{field}: count {count} overflows"))?;
        Ok(self
            .take(n, field)?
            .chunks_exact(4)
            .map(|c| c.try_into().expect("4 bytes")))
    }

    fn finish(&self) -> Result<(), String> {
        if self.at == self.bytes.len() {
            Ok(())
        } else {
            Err(format!(
                "{} trailing bytes after the last field",
                self.bytes.len() - self.at
            ))
        }
    }
}

/// Decodes `mesh.bin`: u32 n_vertices, u32 n_triangles, f32 xyz per vertex, u32×3 per
/// triangle. Indices must be in range.
pub fn parse_mesh(bytes: &[u8]) -> Result<TriangleMesh, String> {
    let mut r = Reader { bytes, at: 0 };
    let nv = r.u32("n_vertices")? as usize;
    let nt = r.u32("n_triangles")? as usize;
    let f: Vec<f32> = r
        .words(nv.saturating_mul(3), "vertices")?
        .map(f32::from_le_bytes)
        .collect();
    let indices: Vec<u32> = r
        .words(nt.saturating_mul(3), "triangles")?
        .map(u32::from_le_bytes)
        .collect();
    r.finish()?;
    if let Some((k, &i)) = indices.iter().enumerate().find(|&(_, &i)| i as usize >= nv) {
        return Err(format!(
            "triangles[{}]: vertex index {i} ≥ n_vertices {nv}",
            k / 3
        ));
    }
    Ok(TriangleMesh {
        positions: f
            .chunks_exact(3)
            .map(|c| Vec3A::new(c[0], c[1], c[2]))
            .collect(),
        indices,
        ..Default::default()
    })
}

/// Decodes `rays_*.bin`: u32 n, then (ox, oy, oz, dx, dy, dz) f32 per ray.
pub fn parse_rays(bytes: &[u8]) -> Result<Vec<Ray>, String> {
    let mut r = Reader { bytes, at: 0 };
    let n = r.u32("n_rays")? as usize;
    let f: Vec<f32> = r
        .words(n.saturating_mul(6), "rays")?
        .map(f32::from_le_bytes)
        .collect();
    r.finish()?;
    Ok(f.chunks_exact(6)
        .map(|c| Ray {
            o: Vec3A::new(c[0], c[1], c[2]),
            d: Vec3A::new(c[3], c[4], c[5]),
        })
        .collect())
}

/// Another tracer's closest hits, per ray.
#[derive(Clone, Debug, PartialEq)]
pub struct Hits {
    /// Hit parameter (+∞ on a miss).
    pub t: Vec<f32>,
    /// Triangle id, −1 on a miss.
    pub prim: Vec<i32>,
}

/// Decodes `hits_*.bin`: u32 n, f32 t[n], i32 prim[n].
pub fn parse_hits(bytes: &[u8]) -> Result<Hits, String> {
    let mut r = Reader { bytes, at: 0 };
    let n = r.u32("n")? as usize;
    let t = r.words(n, "t")?.map(f32::from_le_bytes).collect();
    let prim = r.words(n, "prim")?.map(i32::from_le_bytes).collect();
    r.finish()?;
    Ok(Hits { t, prim })
}

fn load<T>(path: &Path, parse: impl Fn(&[u8]) -> Result<T, String>) -> Result<T, BenchError> {
    let bytes = std::fs::read(path).map_err(|source| BenchError::Io {
        path: path.into(),
        source,
    })?;
    parse(&bytes).map_err(|what| BenchError::Format {
        path: path.into(),
        what,
    })
}

/// What to run.
#[derive(Clone, Debug)]
pub struct Options {
    /// `mesh.bin`.
    pub mesh: PathBuf,
    /// `rays_*.bin`.
    pub rays: PathBuf,
    /// Trace threads (each takes one contiguous share of the rays).
    pub threads: usize,
    /// Timed passes; the fastest counts.
    pub repeats: usize,
    /// `hits_*.bin` to compare with, if any.
    pub hits: Option<PathBuf>,
}

/// The figures, as the command prints them.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    /// Triangles in the mesh.
    pub n_triangles: usize,
    /// Rays traced per pass.
    pub n_rays: usize,
    /// Trace threads.
    pub threads: usize,
    /// BVH build time, seconds (not part of the throughput).
    pub build_s: f64,
    /// Fastest pass, seconds.
    pub trace_s: f64,
    /// Million closest-hit rays per second in the fastest pass.
    pub mrays_per_s: f64,
    /// CPU seconds (all trace threads) of the pass with the least, where the OS reports
    /// it per thread (Linux): on a shared machine this is steadier than wall time.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trace_cpu_s: Option<f64>,
    /// Share of rays that hit something.
    pub hit_fraction: f64,
    /// Share of rays agreeing with `--hits` (t within relative 1e-4 and the same
    /// triangle, or a triangle sharing a vertex with it at matching t), if given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub agree: Option<f64>,
    /// Rays one side hit and the other missed, if `--hits` was given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hit_miss_mismatches: Option<usize>,
}

/// Closest hit (t, triangle) per ray, traced by `threads` threads.
pub fn trace(accel: &Accel, rays: &[Ray], threads: usize) -> Vec<Option<(f32, u32)>> {
    trace_timed(accel, rays, threads).0
}

/// [`trace`], and the CPU seconds its threads spent, summed, where the OS reports them
/// per thread (Linux), to the nanosecond, so short passes time well.
fn trace_timed(
    accel: &Accel,
    rays: &[Ray],
    threads: usize,
) -> (Vec<Option<(f32, u32)>>, Option<f64>) {
    let mut out = vec![None; rays.len()];
    let chunk = rays.len().div_ceil(threads.max(1)).max(1);
    let cpu = std::thread::scope(|s| {
        let workers: Vec<_> = rays
            .chunks(chunk)
            .zip(out.chunks_mut(chunk))
            .map(|(rs, os)| {
                s.spawn(move || {
                    let c0 = crate::cputime::thread_cpu_s();
                    for (r, o) in rs.iter().zip(os) {
                        *o = accel
                            .intersect_t(r, f32::INFINITY)
                            .map(|(t, _, prim)| (t, prim));
                    }
                    Some(crate::cputime::thread_cpu_s()? - c0?)
                })
            })
            .collect();
        workers
            .into_iter()
            .map(|w| w.join().expect("trace thread panicked"))
            .sum::<Option<f64>>()
    });
    (out, cpu)
}

/// Whether our hit and the reference's agree (see [`Report::agree`]).
pub fn hits_agree(
    mesh: &TriangleMesh,
    ours: Option<(f32, u32)>,
    t_ref: f32,
    prim_ref: i32,
) -> bool {
    match (ours, prim_ref >= 0) {
        (None, false) => true,
        (Some((t, prim)), true) => {
            if (t - t_ref).abs() > 1e-4 * t_ref.abs() {
                return false;
            }
            let pr = prim_ref as u32;
            if prim == pr {
                return true;
            }
            if pr >= mesh.triangle_count() {
                return false;
            }
            let (a, b) = (mesh.triangle(prim), mesh.triangle(pr));
            a.iter().any(|p| b.contains(p))
        }
        _ => false,
    }
}

/// Loads, builds, traces `repeats` times, and compares.
pub fn run(opts: &Options) -> Result<Report, BenchError> {
    let mesh = load(&opts.mesh, parse_mesh)?;
    let rays = load(&opts.rays, parse_rays)?;
    let reference = opts
        .hits
        .as_deref()
        .map(|p| load(p, parse_hits))
        .transpose()?;
    if let (Some(h), Some(p)) = (&reference, &opts.hits)
        && h.t.len() != rays.len()
    {
        return Err(BenchError::Format {
            path: p.clone(),
            what: format!("n = {} but the ray file has {} rays", h.t.len(), rays.len()),
        });
    }
    let n_triangles = mesh.triangle_count() as usize;
    let t0 = Instant::now();
    let accel = Accel::build(vec![Shape::Mesh(mesh)]);
    let build_s = t0.elapsed().as_secs_f64();
    let threads = opts.threads.max(1);
    let mut best = f64::INFINITY;
    let mut best_cpu: Option<f64> = None;
    let mut hits = Vec::new();
    for _ in 0..opts.repeats.max(1) {
        let t = Instant::now();
        let cpu;
        (hits, cpu) = trace_timed(&accel, &rays, threads);
        best = best.min(t.elapsed().as_secs_f64());
        if let Some(c) = cpu {
            best_cpu = Some(best_cpu.map_or(c, |b: f64| b.min(c)));
        }
    }
    let n = rays.len().max(1) as f64;
    let Shape::Mesh(mesh) = &accel.shapes()[0] else {
        unreachable!("built from one mesh")
    };
    let (agree, mismatches) = match &reference {
        Some(h) => {
            let ok = (0..rays.len())
                .filter(|&i| hits_agree(mesh, hits[i], h.t[i], h.prim[i]))
                .count();
            let mm = (0..rays.len())
                .filter(|&i| hits[i].is_some() != (h.prim[i] >= 0))
                .count();
            (Some(ok as f64 / n), Some(mm))
        }
        None => (None, None),
    };
    Ok(Report {
        n_triangles,
        n_rays: rays.len(),
        threads,
        build_s,
        trace_s: best,
        mrays_per_s: rays.len() as f64 / best / 1e6,
        trace_cpu_s: best_cpu,
        hit_fraction: hits.iter().filter(|h| h.is_some()).count() as f64 / n,
        agree,
        hit_miss_mismatches: mismatches,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn le(words: &[u32]) -> Vec<u8> {
        words.iter().flat_map(|w| w.to_le_bytes()).collect()
    }

    #[test]
    fn mesh_round_trips_and_rejects_bad_indices_and_truncation() {
        let f = |x: f32| x.to_bits();
        let mut w = vec![3, 1];
        w.extend([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.5].map(f));
        w.extend([0, 1, 2]);
        let m = parse_mesh(&le(&w)).unwrap();
        assert_eq!(m.triangle_count(), 1);
        assert_eq!(m.triangle(0)[2], Vec3A::new(0.0, 1.0, 0.5));
        let mut bad = w.clone();
        *bad.last_mut().unwrap() = 3;
        assert!(parse_mesh(&le(&bad)).unwrap_err().contains("triangles[0]"));
        let bytes = le(&w);
        assert!(
            parse_mesh(&bytes[..bytes.len() - 1])
                .unwrap_err()
                .contains("triangles")
        );
        let mut long = bytes.clone();
        long.push(0);
        assert!(parse_mesh(&long).unwrap_err().contains("trailing"));
        // A huge count must fail on size, not try to allocate.
        assert!(parse_mesh(&le(&[u32::MAX, u32::MAX])).is_err());
    }

    #[test]
    fn rays_and_hits_decode_field_by_field() {
        let mut w = vec![2];
        w.extend(
            [
                1.0f32, 2.0, 3.0, 0.0, 0.0, -1.0, 4.0, 5.0, 6.0, 1.0, 0.0, 0.0,
            ]
            .map(f32::to_bits),
        );
        let r = parse_rays(&le(&w)).unwrap();
        assert_eq!(r[1].o, Vec3A::new(4.0, 5.0, 6.0));
        assert_eq!(r[0].d, -Vec3A::Z);
        assert!(parse_rays(&le(&w[..12])).unwrap_err().contains("rays"));

        let mut h = vec![2, 1.5f32.to_bits(), f32::INFINITY.to_bits()];
        h.extend([7u32, (-1i32) as u32]);
        let hits = parse_hits(&le(&h)).unwrap();
        assert_eq!(
            hits,
            Hits {
                t: vec![1.5, f32::INFINITY],
                prim: vec![7, -1]
            }
        );
        assert!(parse_hits(&le(&h[..4])).unwrap_err().contains("prim"));
    }

    #[test]
    fn agreement_accepts_ties_on_shared_edges_only() {
        let mesh = TriangleMesh {
            positions: vec![
                Vec3A::ZERO,
                Vec3A::X,
                Vec3A::Y,
                Vec3A::ONE,
                Vec3A::splat(5.0),
                Vec3A::splat(6.0),
            ],
            indices: vec![0, 1, 2, 1, 3, 2, 4, 5, 3],
            ..Default::default()
        };
        assert!(hits_agree(&mesh, None, f32::INFINITY, -1));
        assert!(hits_agree(&mesh, Some((2.0, 0)), 2.0001, 0));
        assert!(!hits_agree(&mesh, Some((2.0, 0)), 2.01, 0));
        assert!(
            hits_agree(&mesh, Some((2.0, 1)), 2.0, 0),
            "neighbours share an edge"
        );
        assert!(
            !hits_agree(&mesh, Some((2.0, 2)), 2.0, 0),
            "no shared vertex"
        );
        assert!(!hits_agree(&mesh, None, 2.0, 0));
        assert!(!hits_agree(&mesh, Some((2.0, 0)), f32::INFINITY, -1));
    }

    #[test]
    fn run_names_the_file_that_is_missing() {
        let opts = Options {
            mesh: "/nonexistent/mesh.bin".into(),
            rays: "/nonexistent/rays.bin".into(),
            threads: 1,
            repeats: 1,
            hits: None,
        };
        assert!(
            run(&opts)
                .unwrap_err()
                .to_string()
                .contains("/nonexistent/mesh.bin")
        );
    }

    #[test]
    fn run_traces_a_generated_mesh_and_agrees_with_itself() {
        let dir = tempfile::tempdir().unwrap();
        // Two triangles facing +z, rays down the z axis through a grid.
        let mut m = vec![4, 2];
        m.extend(
            [
                0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0, 0.0,
            ]
            .map(f32::to_bits),
        );
        m.extend([0, 1, 2, 0, 2, 3]);
        let mut r = vec![16];
        let mut h_t = vec![16];
        let mut h_p = vec![];
        for i in 0..16 {
            let (x, y) = ((i % 4) as f32 * 0.4 - 0.1, (i / 4) as f32 * 0.3 + 0.05);
            r.extend([x, y, 2.0, 0.0, 0.0, -1.0].map(f32::to_bits));
            let inside = (0.0..=1.0).contains(&x);
            h_t.push(if inside { 2.0f32 } else { f32::INFINITY }.to_bits());
            h_p.push(if !inside {
                -1i32
            } else if x >= y {
                0
            } else {
                1
            } as u32);
        }
        h_t.extend(h_p);
        let (mp, rp, hp) = (
            dir.path().join("m.bin"),
            dir.path().join("r.bin"),
            dir.path().join("h.bin"),
        );
        std::fs::write(&mp, le(&m)).unwrap();
        std::fs::write(&rp, le(&r)).unwrap();
        std::fs::write(&hp, le(&h_t)).unwrap();
        let rep = run(&Options {
            mesh: mp,
            rays: rp,
            threads: 2,
            repeats: 1,
            hits: Some(hp),
        })
        .unwrap();
        assert_eq!(rep.n_rays, 16);
        assert_eq!(rep.agree, Some(1.0));
        assert_eq!(rep.hit_fraction, 8.0 / 16.0);
        if cfg!(target_os = "linux") {
            let cpu = rep.trace_cpu_s.expect("per-thread CPU time on Linux");
            assert!(cpu > 0.0 && cpu < 10.0, "{cpu}");
        }
    }
}
