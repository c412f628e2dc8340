//! Shape metrics: Chamfer distance, normal consistency, IoU.

use crate::{Bvh, Mesh, add, len, normalise, scale, sub};
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use serde::Serialize;

/// Points sampled uniformly by area on a mesh, with the normals of their faces.
#[derive(Clone, Debug)]
pub struct SurfaceSamples {
    pub points: Vec<[f32; 3]>,
    pub normals: Vec<[f32; 3]>,
}

/// `n` points uniformly by area (deterministic for `seed`).
pub fn sample_surface(mesh: &Mesh, n: usize, seed: u64) -> SurfaceSamples {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let areas: Vec<f64> = (0..mesh.faces.len())
        .map(|f| 0.5 * len(mesh.face_cross(f)) as f64)
        .collect();
    let mut cdf = Vec::with_capacity(areas.len());
    let mut acc = 0.0;
    for a in &areas {
        acc += a;
        cdf.push(acc);
    }
    let mut points = Vec::with_capacity(n);
    let mut normals = Vec::with_capacity(n);
    if acc <= 0.0 {
        return SurfaceSamples { points, normals };
    }
    for _ in 0..n {
        let u = rng.random::<f64>() * acc;
        let f = cdf.partition_point(|&c| c < u).min(cdf.len() - 1);
        let [a, b, c] = mesh.triangle(f);
        let (mut r1, mut r2) = (rng.random::<f32>(), rng.random::<f32>());
        if r1 + r2 > 1.0 {
            r1 = 1.0 - r1;
            r2 = 1.0 - r2;
        }
        points.push(add(a, add(scale(sub(b, a), r1), scale(sub(c, a), r2))));
        normals.push(normalise(mesh.face_cross(f)));
    }
    SurfaceSamples { points, normals }
}

/// Symmetric Chamfer distance between two surfaces.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct ChamferReport {
    /// `½ (mean d(a, B)² + mean d(b, A)²)`.
    pub chamfer_l2: f64,
    /// `½ (mean d(a, B) + mean d(b, A))`.
    pub chamfer_l1: f64,
    /// Largest of all sample distances (one-sided Hausdorff, both ways).
    pub hausdorff: f64,
}

fn one_sided(from: &SurfaceSamples, to: &Bvh) -> (f64, f64, f64, Vec<u32>) {
    let res: Vec<(f32, u32)> = from
        .points
        .par_iter()
        .map(|&p| {
            to.closest(p)
                .map_or((f32::INFINITY, 0), |c| (c.distance, c.face))
        })
        .collect();
    let n = res.len().max(1) as f64;
    let l1 = res.iter().map(|r| r.0 as f64).sum::<f64>() / n;
    let l2 = res.iter().map(|r| (r.0 as f64).powi(2)).sum::<f64>() / n;
    let max = res.iter().map(|r| r.0 as f64).fold(0.0, f64::max);
    (l1, l2, max, res.into_iter().map(|r| r.1).collect())
}

/// How a comparison of two meshes samples them: `samples` area-weighted points on
/// each surface, drawn from `seed` (and `seed + 1` for the second).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sampling {
    pub samples: usize,
    pub seed: u64,
}

impl Sampling {
    /// What the project compares decoded, edited and live shapes with (evaluation,
    /// the benchmarks, the live frames' checks): 30,000 points a mesh, seed 0.
    pub const DEFAULT: Sampling = Sampling {
        samples: 30_000,
        seed: 0,
    };
}

impl Default for Sampling {
    fn default() -> Self {
        Sampling::DEFAULT
    }
}

/// Chamfer distance between samples of `a` and `b`, distances measured to the other
/// *surface* (exact, through its BVH) rather than to its samples.
pub fn chamfer(a: &Mesh, b: &Mesh, sampling: Sampling) -> ChamferReport {
    let Sampling { samples, seed } = sampling;
    let (sa, sb) = (
        sample_surface(a, samples, seed),
        sample_surface(b, samples, seed + 1),
    );
    let (ba, bb) = (Bvh::new(a), Bvh::new(b));
    let (l1a, l2a, ma, _) = one_sided(&sa, &bb);
    let (l1b, l2b, mb, _) = one_sided(&sb, &ba);
    ChamferReport {
        chamfer_l2: 0.5 * (l2a + l2b),
        chamfer_l1: 0.5 * (l1a + l1b),
        hausdorff: ma.max(mb),
    }
}

/// Mean `|n_a · n_b|` between each sample's normal and the normal of the closest face of
/// the other mesh, both ways (1 for identical surfaces).
pub fn normal_consistency(a: &Mesh, b: &Mesh, sampling: Sampling) -> f64 {
    let Sampling { samples, seed } = sampling;
    let (sa, sb) = (
        sample_surface(a, samples, seed),
        sample_surface(b, samples, seed + 1),
    );
    let (ba, bb) = (Bvh::new(a), Bvh::new(b));
    let side = |s: &SurfaceSamples, other: &Bvh, m: &Mesh| {
        let (_, _, _, faces) = one_sided(s, other);
        let n = faces.len().max(1) as f64;
        faces
            .iter()
            .zip(&s.normals)
            .map(|(&f, na)| {
                let nb = normalise(m.face_cross(f as usize));
                (na[0] * nb[0] + na[1] * nb[1] + na[2] * nb[2]).abs() as f64
            })
            .sum::<f64>()
            / n
    };
    0.5 * (side(&sa, &bb, b) + side(&sb, &ba, a))
}

/// Intersection over union of two inside tests over the same sample points.
pub fn iou_from_inside(a: &[bool], b: &[bool]) -> f64 {
    let inter = a.iter().zip(b).filter(|(x, y)| **x && **y).count();
    let uni = a.iter().zip(b).filter(|(x, y)| **x || **y).count();
    if uni == 0 {
        1.0
    } else {
        inter as f64 / uni as f64
    }
}

/// Uniform random points in `[-extent, extent]^3`.
pub fn uniform_points(n: usize, extent: f32, seed: u64) -> Vec<[f32; 3]> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    (0..n)
        .map(|_| [0; 3].map(|_: i32| rng.random_range(-extent..extent)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::icosphere;

    #[test]
    fn contours_read_back_as_written() {
        let c = Contours {
            points: vec![[0.5, 0.0], [0.0, 0.5], [-0.5, -0.25]],
            segments: vec![[0, 1], [1, 2], [2, 0]],
        };
        let path = std::env::temp_dir().join(format!("idrag-contour-{}.obj", std::process::id()));
        c.save_obj(&path).unwrap();
        assert_eq!(Contours::load_obj(&path).unwrap(), c);
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn chamfer_of_concentric_spheres_is_the_radius_gap() {
        let (a, b) = (icosphere(4, 0.5), icosphere(4, 0.6));
        let c = chamfer(
            &a,
            &b,
            Sampling {
                samples: 4000,
                seed: 1,
            },
        );
        assert!((c.chamfer_l1 - 0.1).abs() < 3e-3, "{c:?}");
        assert!((c.chamfer_l2 - 0.01).abs() < 6e-4, "{c:?}");
        let same = chamfer(
            &a,
            &a,
            Sampling {
                samples: 2000,
                seed: 1,
            },
        );
        assert!(same.chamfer_l1 < 1e-6, "{same:?}");
        assert!(
            normal_consistency(
                &a,
                &b,
                Sampling {
                    samples: 2000,
                    seed: 1
                }
            ) > 0.99
        );
    }

    #[test]
    fn iou_counts_by_hand() {
        let a = [true, true, false, false];
        let b = [true, false, true, false];
        assert!((iou_from_inside(&a, &b) - 1.0 / 3.0).abs() < 1e-12);
    }
}

/// A closed 2D contour set, as `idrag mesh` writes for 2D models (OBJ `v` and `l`).
#[derive(Clone, Debug, PartialEq)]
pub struct Contours {
    pub points: Vec<[f32; 2]>,
    pub segments: Vec<[u32; 2]>,
}

impl From<crate::MarchingSquaresOutput> for Contours {
    fn from(m: crate::MarchingSquaresOutput) -> Self {
        Contours {
            points: m.points,
            segments: m.segments,
        }
    }
}

impl Contours {
    /// The OBJ polyline: `v x y 0` per point, `l i j` per segment (1-based).
    pub fn to_obj(&self) -> String {
        let mut s = String::from("# zero contour written by implicit-drag\n");
        for p in &self.points {
            s.push_str(&format!("v {} {} 0\n", p[0], p[1]));
        }
        for [a, b] in &self.segments {
            s.push_str(&format!("l {} {}\n", a + 1, b + 1));
        }
        s
    }

    /// Writes [`Contours::to_obj`] atomically.
    pub fn save_obj(&self, path: &std::path::Path) -> Result<(), crate::MeshError> {
        idrag_files::write_atomic(path, self.to_obj().as_bytes()).map_err(|source| {
            crate::MeshError::Write {
                path: path.into(),
                source,
            }
        })
    }

    /// Reads an OBJ polyline (`v x y [z]`, `l i j ...`); errors name the file and line.
    pub fn load_obj(path: &std::path::Path) -> Result<Contours, crate::MeshError> {
        let text = idrag_files::read_text(path).map_err(|e| crate::MeshError::Io {
            path: path.into(),
            source: e,
        })?;
        let bad = |line: usize, m: &str| crate::MeshError::Parse {
            path: path.into(),
            message: format!("line {line}: {m}"),
        };
        let (mut points, mut segments) = (Vec::new(), Vec::new());
        for (i, l) in text.lines().enumerate() {
            let mut w = l.split_whitespace();
            match w.next() {
                Some("v") => {
                    let c: Vec<f32> = w
                        .map(|x| x.parse::<f32>())
                        .collect::<Result<_, _>>()
                        .map_err(|_| bad(i + 1, "bad vertex"))?;
                    if c.len() < 2 || c.iter().any(|v| !v.is_finite()) {
                        return Err(bad(i + 1, "a vertex needs 2 finite coordinates"));
                    }
                    points.push([c[0], c[1]]);
                }
                Some("l") => {
                    let ids: Vec<u32> = w
                        .map(|x| x.split('/').next().unwrap_or("").parse::<u32>())
                        .collect::<Result<_, _>>()
                        .map_err(|_| bad(i + 1, "bad line element"))?;
                    for pair in ids.windows(2) {
                        if pair[0] == 0
                            || pair[1] == 0
                            || pair[0] as usize > points.len()
                            || pair[1] as usize > points.len()
                        {
                            return Err(bad(i + 1, "line index out of range"));
                        }
                        segments.push([pair[0] - 1, pair[1] - 1]);
                    }
                }
                _ => {}
            }
        }
        if segments.is_empty() {
            return Err(crate::MeshError::Parse {
                path: path.into(),
                message: "has no `l` elements (no 2D contour)".into(),
            });
        }
        Ok(Contours { points, segments })
    }

    fn seg(&self, s: &[u32; 2]) -> ([f32; 2], [f32; 2]) {
        (self.points[s[0] as usize], self.points[s[1] as usize])
    }

    /// Distance from `q` to the nearest segment.
    pub fn distance(&self, q: [f32; 2]) -> f32 {
        self.segments
            .iter()
            .map(|s| {
                let (a, b) = self.seg(s);
                let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
                let l2 = (dx * dx + dy * dy).max(1e-20);
                let t = (((q[0] - a[0]) * dx + (q[1] - a[1]) * dy) / l2).clamp(0.0, 1.0);
                ((q[0] - a[0] - t * dx).powi(2) + (q[1] - a[1] - t * dy).powi(2)).sqrt()
            })
            .fold(f32::INFINITY, f32::min)
    }

    /// Inside by the even-odd rule (the contours are closed).
    pub fn inside(&self, q: [f32; 2]) -> bool {
        let mut c = false;
        for s in &self.segments {
            let (a, b) = self.seg(s);
            if (a[1] > q[1]) != (b[1] > q[1])
                && q[0] < a[0] + (q[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1])
            {
                c = !c;
            }
        }
        c
    }

    /// `n` points spread evenly by length.
    pub fn sample(&self, n: usize) -> Vec<[f32; 2]> {
        let lens: Vec<f32> = self
            .segments
            .iter()
            .map(|s| {
                let (a, b) = self.seg(s);
                ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt()
            })
            .collect();
        let total: f32 = lens.iter().sum();
        let mut out = Vec::with_capacity(n);
        let (mut acc, mut k) = (0.0f32, 0usize);
        for i in 0..n {
            let target = (i as f32 + 0.5) / n as f32 * total;
            while k + 1 < lens.len() && acc + lens[k] < target {
                acc += lens[k];
                k += 1;
            }
            let (a, b) = self.seg(&self.segments[k]);
            let t = ((target - acc) / lens[k].max(1e-20)).clamp(0.0, 1.0);
            out.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
        }
        out
    }
}

/// Chamfer distances and the IoU of the inside regions (on a grid of `grid²` points
/// over both bounding boxes) between two 2D contour sets.
pub fn contour_metrics(
    a: &Contours,
    b: &Contours,
    samples: usize,
    grid: usize,
) -> (ChamferReport, f64) {
    let one = |from: &Contours, to: &Contours| -> (f64, f64, f64) {
        let d: Vec<f64> = from
            .sample(samples)
            .par_iter()
            .map(|&p| to.distance(p) as f64)
            .collect();
        let n = d.len().max(1) as f64;
        (
            d.iter().sum::<f64>() / n,
            d.iter().map(|x| x * x).sum::<f64>() / n,
            d.iter().copied().fold(0.0, f64::max),
        )
    };
    let (l1a, l2a, ma) = one(a, b);
    let (l1b, l2b, mb) = one(b, a);
    let all = a.points.iter().chain(&b.points);
    let lo = all
        .clone()
        .fold([f32::INFINITY; 2], |m, p| [m[0].min(p[0]), m[1].min(p[1])]);
    let hi = all.fold([f32::NEG_INFINITY; 2], |m, p| {
        [m[0].max(p[0]), m[1].max(p[1])]
    });
    let pts: Vec<[f32; 2]> = (0..grid * grid)
        .map(|i| {
            let (x, y) = ((i % grid) as f32 + 0.5, (i / grid) as f32 + 0.5);
            [
                lo[0] + x / grid as f32 * (hi[0] - lo[0]),
                lo[1] + y / grid as f32 * (hi[1] - lo[1]),
            ]
        })
        .collect();
    let ia: Vec<bool> = pts.par_iter().map(|&p| a.inside(p)).collect();
    let ib: Vec<bool> = pts.par_iter().map(|&p| b.inside(p)).collect();
    (
        ChamferReport {
            chamfer_l2: 0.5 * (l2a + l2b),
            chamfer_l1: 0.5 * (l1a + l1b),
            hausdorff: ma.max(mb),
        },
        iou_from_inside(&ia, &ib),
    )
}
