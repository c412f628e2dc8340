//! Re-distancing a procedural model: its zero set meshed finely (3D: marching
//! cubes in a narrow band; 2D: marching squares), the mesh vertices projected
//! onto the zero set by Newton steps, distances measured to that mesh and the
//! sign taken from the field itself.

use crate::GenerateError;
use crate::sampling::DistanceSource;
use idrag_mesh::{Bvh, Grid, Mesh, marching_cubes, marching_squares, sample_surface};
use idrag_shape::Model;
use rand::{Rng, rngs::StdRng};
use rayon::prelude::*;

/// A procedural model at fixed parameters, with true distances to its zero set.
pub struct ProceduralSource {
    model: Model,
    theta: Vec<f64>,
    theta32: Vec<f32>,
    /// The zero set as triangles (2D: each segment as a vertical triangle standing
    /// on it, whose distance from points of the plane z = 0 is the distance to the segment).
    bvh: Bvh,
    surface: Mesh,
    /// Segments of the 2D zero set, for sampling by length.
    segments: Vec<([f32; 2], [f32; 2])>,
}

/// Four Newton steps ([`idrag_sdf::newton`], central differences in f64) onto the
/// zero set, kept only when they improved the field and stayed local.
fn project(model: &Model, theta: &[f64], p: [f32; 3], dim: usize) -> [f32; 3] {
    let f = |x: &[f64]| model.eval_f64(theta, x);
    let mut at = |x: &[f64]| {
        let h = 1e-6;
        let grad = (0..dim)
            .map(|k| {
                let (mut a, mut b) = (x.to_vec(), x.to_vec());
                a[k] += h;
                b[k] -= h;
                (f(&a) - f(&b)) / (2.0 * h)
            })
            .collect();
        (f(x), grad)
    };
    let start: Vec<f64> = p[..dim].iter().map(|&v| v as f64).collect();
    let steps = idrag_sdf::Newton {
        steps: 4,
        arrived: 0.0,
        ..idrag_sdf::Newton::default()
    };
    let end = idrag_sdf::newton(&mut at, &start, &steps);
    let moved = end
        .x
        .iter()
        .zip(&start)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        .sqrt();
    if end.value.abs() < f(&start).abs() && moved < 0.02 {
        let mut q = p;
        for k in 0..dim {
            q[k] = end.x[k] as f32;
        }
        q
    } else {
        p
    }
}

impl ProceduralSource {
    /// Meshes the zero set at `resolution` cells per side (3D; 2D uses 4× that).
    pub fn new(
        model: &Model,
        theta: &[f64],
        resolution: usize,
    ) -> Result<ProceduralSource, GenerateError> {
        if theta.len() != model.params.len() {
            return Err(GenerateError::Invalid(format!(
                "model `{}` has {} parameters, got {}",
                model.name,
                model.params.len(),
                theta.len()
            )));
        }
        let theta32: Vec<f32> = theta.iter().map(|&t| t as f32).collect();
        let dim = model.dim as usize;
        let (surface, segments) = if dim == 2 {
            let n = resolution * 4 + 1;
            let h = 2.0 / (n - 1) as f32;
            let vals: Vec<f32> = (0..n * n)
                .into_par_iter()
                .map(|i| {
                    model.eval_f32(
                        &theta32,
                        [-1.0 + h * (i % n) as f32, -1.0 + h * (i / n) as f32, 0.0],
                    )
                })
                .collect();
            let ms = marching_squares([n, n], [-1.0, -1.0], h, &vals);
            let pts: Vec<[f32; 2]> = ms
                .points
                .par_iter()
                .map(|p| {
                    let q = project(model, theta, [p[0], p[1], 0.0], 2);
                    [q[0], q[1]]
                })
                .collect();
            let segs: Vec<([f32; 2], [f32; 2])> = ms
                .segments
                .iter()
                .map(|s| (pts[s[0] as usize], pts[s[1] as usize]))
                .collect();
            let mut m = Mesh::default();
            for (a, b) in &segs {
                let i = m.vertices.len() as u32;
                m.vertices
                    .extend([[a[0], a[1], 0.0], [b[0], b[1], 0.0], [b[0], b[1], 1.0]]);
                m.faces.push([i, i + 1, i + 2]);
            }
            (m, segs)
        } else {
            let grid = band_grid(model, &theta32, resolution);
            let mut m = marching_cubes(&grid);
            m.vertices = m
                .vertices
                .par_iter()
                .map(|&p| project(model, theta, p, 3))
                .collect();
            m.compute_normals();
            (m, Vec::new())
        };
        if surface.faces.is_empty() {
            return Err(GenerateError::Invalid(format!(
                "model `{}` has no surface inside the domain for these parameters",
                model.name
            )));
        }
        let bvh = Bvh::new(&surface);
        Ok(ProceduralSource {
            model: model.clone(),
            theta: theta.to_vec(),
            theta32,
            bvh,
            surface,
            segments,
        })
    }

    /// The fine mesh of the zero set (3D), projected onto it.
    pub fn surface_mesh(&self) -> &Mesh {
        &self.surface
    }

    pub fn theta(&self) -> &[f64] {
        &self.theta
    }
}

/// Evaluates the field on a fine grid only near the zero set: a coarse grid first,
/// then the fine samples of the coarse cells that the surface may cross.
fn band_grid(model: &Model, theta: &[f32], res: usize) -> Grid {
    let block = 4usize;
    let res = res.div_ceil(block) * block;
    let coarse = res / block;
    let mut grid = Grid::cube(res, 1.0);
    let hc = 2.0 / coarse as f32;
    let cn = coarse + 1;
    let cvals: Vec<f32> = (0..cn * cn * cn)
        .into_par_iter()
        .map(|i| {
            let (a, b, c) = (i % cn, (i / cn) % cn, i / (cn * cn));
            model.eval_f32(
                theta,
                [
                    -1.0 + hc * a as f32,
                    -1.0 + hc * b as f32,
                    -1.0 + hc * c as f32,
                ],
            )
        })
        .collect();
    // A coarse cell is refined when a corner is within 3 coarse cells' diagonal of the
    // surface by the field's value (generous: blends and warps are not 1-Lipschitz) or
    // its corners change sign.
    let thresh = 3.0 * hc * 3f32.sqrt();
    let mut active = Vec::new();
    for c in 0..coarse {
        for b in 0..coarse {
            for a in 0..coarse {
                let mut lo = f32::INFINITY;
                let (mut neg, mut pos) = (false, false);
                for d in 0..8 {
                    let v =
                        cvals[(a + (d & 1)) + cn * ((b + (d >> 1 & 1)) + cn * (c + (d >> 2 & 1)))];
                    lo = lo.min(v.abs());
                    neg |= v < 0.0;
                    pos |= v >= 0.0;
                }
                if lo < thresh || (neg && pos) {
                    active.push((a, b, c));
                }
            }
        }
    }
    let mut idx: Vec<usize> = active
        .iter()
        .flat_map(|&(a, b, c)| {
            let g = &grid;
            (0..=block).flat_map(move |k| {
                (0..=block).flat_map(move |j| {
                    (0..=block).map(move |i| g.index(a * block + i, b * block + j, c * block + k))
                })
            })
        })
        .collect();
    idx.sort_unstable();
    idx.dedup();
    let n = grid.n[0];
    let h = grid.spacing;
    let vals: Vec<f32> = idx
        .par_iter()
        .map(|&i| {
            model.eval_f32(
                theta,
                [
                    -1.0 + h * (i % n) as f32,
                    -1.0 + h * ((i / n) % n) as f32,
                    -1.0 + h * (i / (n * n)) as f32,
                ],
            )
        })
        .collect();
    for (i, v) in idx.into_iter().zip(vals) {
        grid.values[i] = v;
    }
    grid
}

impl DistanceSource for ProceduralSource {
    fn dim(&self) -> u8 {
        self.model.dim
    }
    fn surface_points(&self, n: usize, rng: &mut StdRng) -> Vec<[f32; 3]> {
        if self.model.dim == 3 {
            return sample_surface(&self.surface, n, rng.random()).points;
        }
        let lens: Vec<f32> = self
            .segments
            .iter()
            .map(|(a, b)| ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt())
            .collect();
        let mut cdf = Vec::with_capacity(lens.len());
        let mut acc = 0.0f64;
        for l in &lens {
            acc += *l as f64;
            cdf.push(acc);
        }
        (0..n)
            .map(|_| {
                let u = rng.random::<f64>() * acc;
                let s = cdf.partition_point(|&c| c < u).min(cdf.len() - 1);
                let t: f32 = rng.random();
                let (a, b) = self.segments[s];
                [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), 0.0]
            })
            .collect()
    }
    fn signed_distance(&self, p: [f32; 3]) -> f32 {
        let q = if self.model.dim == 2 {
            [p[0], p[1], 0.0]
        } else {
            p
        };
        let d = self.bvh.closest(q).map_or(f32::INFINITY, |c| c.distance);
        if self.model.eval_f32(&self.theta32, q) < 0.0 {
            -d
        } else {
            d
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An independent estimate of the distance: the nearest of many points near `q`
    /// projected onto the zero set by Newton steps (no mesh involved).
    pub(crate) fn brute_distance(
        model: &Model,
        theta: &[f64],
        q: [f32; 3],
        guess: f32,
        seed: u64,
    ) -> f32 {
        let dim = model.dim as usize;
        let mut s = seed;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 33) as f32 / (1u64 << 31) as f32) * 2.0 - 1.0
        };
        let r = guess.abs() * 1.3 + 0.01;
        let mut best = f32::INFINITY;
        for _ in 0..4000 {
            let mut c = q;
            for k in 0..dim {
                c[k] += r * rnd();
            }
            let mut x = c;
            for _ in 0..3 {
                x = project(model, theta, x, dim);
            }
            if model
                .eval_f64(theta, &[x[0] as f64, x[1] as f64, x[2] as f64][..dim])
                .abs()
                < 1e-5
            {
                let d = (0..dim).map(|k| (x[k] - q[k]).powi(2)).sum::<f32>().sqrt();
                best = best.min(d);
            }
        }
        best
    }

    #[test]
    fn sphere_and_circle_distances_are_exact() {
        let sphere = idrag_shape::families::builtin("sphere").unwrap();
        let src = ProceduralSource::new(&sphere, &[0.5, 0.0, 0.0, 0.0], 128).unwrap();
        for q in [
            [0.0f32, 0.0, 0.0],
            [0.55, 0.1, 0.0],
            [0.2, -0.3, 0.1],
            [0.9, 0.9, 0.0],
        ] {
            let exact = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt() - 0.5;
            let d = src.signed_distance(q);
            assert!(
                (d - exact).abs() < 1e-3 + 0.02 * exact.abs(),
                "{q:?}: {d} vs {exact}"
            );
        }
        let circle = idrag_shape::families::builtin("circle").unwrap();
        let src = ProceduralSource::new(&circle, &[0.4, 0.1, 0.0], 128).unwrap();
        for q in [[0.1f32, 0.0, 0.0], [0.55, 0.1, 0.0], [-0.3, 0.3, 0.0]] {
            let exact = ((q[0] - 0.1) * (q[0] - 0.1) + q[1] * q[1]).sqrt() - 0.4;
            let d = src.signed_distance(q);
            assert!((d - exact).abs() < 2e-4, "{q:?}: {d} vs {exact}");
        }
    }

    #[test]
    fn family_distances_match_an_independent_computation() {
        use rand::SeedableRng;
        for name in ["glyph", "table", "vase"] {
            let m = idrag_shape::families::builtin(name).unwrap();
            let mut rng = StdRng::seed_from_u64(5);
            let theta = m.sample(&mut rng);
            let src = ProceduralSource::new(&m, &theta, crate::DEFAULT_RESOLUTION).unwrap();
            let pts = src.surface_points(30, &mut rng);
            // The brute-force distances are independent of each other: on every core.
            let checked: Vec<([f32; 3], f32, f32)> = pts
                .par_iter()
                .enumerate()
                .filter_map(|(i, p)| {
                    let mut q = *p;
                    for k in 0..m.dim as usize {
                        q[k] += 0.05 * (((i * 7 + k * 3) % 11) as f32 / 5.0 - 1.0);
                    }
                    let d = src.signed_distance(q);
                    (d.abs() <= 0.1).then(|| (q, d, brute_distance(&m, &theta, q, d, i as u64)))
                })
                .collect();
            let mut worst = 0.0f32;
            for (q, d, b) in checked {
                let err = (d.abs() - b).abs();
                worst = worst.max(err / (1e-3 + 0.02 * b));
                assert!(
                    err <= 1e-3 + 0.02 * b,
                    "{name} at {q:?}: mesh {d}, independent {b}"
                );
            }
            eprintln!("{name}: worst error / tolerance = {worst:.3}");
        }
    }
}
