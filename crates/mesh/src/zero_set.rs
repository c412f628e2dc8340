//! The zero set of any value field, dense or surface-adaptive: what `idrag mesh`, the
//! evaluation and the studio's exports call.

use crate::adaptive::{
    AdaptiveOptions, AdaptiveStats, MeshProgress, marching_cubes_adaptive,
    marching_squares_adaptive,
};
use crate::{Grid, MarchingSquaresOutput, Mesh, MeshError, marching_cubes, marching_squares};
use idrag_sdf::Sdf;

/// Dense grids evaluate every lattice point; adaptive ones only near the surface.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Meshing {
    Dense,
    #[default]
    Adaptive,
}

/// Resolutions the adaptive mesher takes ([`idrag_limits::GRID_RESOLUTION`]): a
/// coarser grid has nothing to refine; at the top, a surface's lattice points take
/// about a gigabyte. The dense mesher stops at [`idrag_limits::DENSE_RESOLUTION`]:
/// `513³` values are half a gigabyte.
use idrag_limits::{ADAPTIVE_POINTS, DENSE_RESOLUTION, GRID_RESOLUTION};

/// How to mesh.
#[derive(Clone, Debug, Default)]
pub struct MeshOptions {
    pub method: Meshing,
    /// Resolution, domain and the adaptive mesher's bound settings.
    pub grid: AdaptiveOptions,
}

impl MeshOptions {
    pub fn at(resolution: usize) -> Self {
        MeshOptions {
            method: Meshing::Adaptive,
            grid: AdaptiveOptions::at(resolution),
        }
    }

    pub fn dense(resolution: usize) -> Self {
        MeshOptions {
            method: Meshing::Dense,
            grid: AdaptiveOptions::at(resolution),
        }
    }
}

/// A field's zero set: a surface (3D) or a contour (2D).
#[derive(Clone, Debug)]
pub enum ZeroSet {
    Surface(Mesh),
    Contour(MarchingSquaresOutput),
}

/// The zero set and what it cost.
#[derive(Clone, Debug)]
pub struct Meshed {
    pub zero_set: ZeroSet,
    pub stats: AdaptiveStats,
}

/// Samples a 3D field on the grid of `[-extent, extent]³` with `res` cells per side, in
/// slabs so that a batch stays bounded; `progress(slabs done, slabs)` after each.
pub fn sample_grid(
    sdf: &dyn Sdf,
    res: usize,
    extent: f32,
    progress: &mut dyn FnMut(usize, usize),
) -> Grid {
    let mut g = Grid::cube(res, extent);
    let n = g.n[0];
    let mut pts = Vec::with_capacity(n * n);
    let mut vals = vec![0.0f32; n * n];
    for k in 0..n {
        pts.clear();
        for j in 0..n {
            for i in 0..n {
                pts.push(g.point(i, j, k));
            }
        }
        sdf.eval_batch(&pts, &mut vals);
        let start = g.index(0, 0, k);
        g.values[start..start + n * n].copy_from_slice(&vals);
        progress(k + 1, n);
    }
    g
}

/// A 2D field's values on the `(res + 1)²` lattice of `[-extent, extent]²`, x fastest.
pub fn sample_square(sdf: &dyn Sdf, res: usize, extent: f32) -> Vec<f32> {
    let n = res + 1;
    let h = 2.0 * extent / res as f32;
    let pts: Vec<[f32; 3]> = (0..n * n)
        .map(|i| {
            [
                -extent + h * (i % n) as f32,
                -extent + h * (i / n) as f32,
                0.0,
            ]
        })
        .collect();
    let mut v = vec![0.0; pts.len()];
    sdf.eval_batch(&pts, &mut v);
    v
}

/// The zero set of `sdf` (2D or 3D); an error if the resolution is out of range or
/// the zero set is empty in the domain.
pub fn mesh_zero_set(
    sdf: &dyn Sdf,
    opts: &MeshOptions,
    progress: &mut dyn FnMut(MeshProgress),
) -> Result<Meshed, MeshError> {
    let g = &opts.grid;
    let res = g.resolution;
    let limit = match opts.method {
        Meshing::Adaptive => GRID_RESOLUTION,
        Meshing::Dense => DENSE_RESOLUTION,
    };
    limit
        .check("the resolution", res)
        .map_err(|e| MeshError::Geometry(e.to_string()))?;
    let dim = sdf.dim();
    let dense_points = (res + 1).pow(dim as u32);
    let meshed = match opts.method {
        Meshing::Adaptive => {
            // Where the dense grid is allowed, an adaptive run that would evaluate a
            // quarter of it is slower than the dense one (values in a map, keys of
            // every cell): stop it there and sample the grid.
            let dense_ok = DENSE_RESOLUTION.check("", res).is_ok();
            let mut adaptive = g.clone();
            if dense_ok {
                adaptive.max_points = adaptive.max_points.min(dense_points / 4).max(1);
                adaptive.dense_above = Some(dense_points / 4);
            }
            let run = if dim == 3 {
                marching_cubes_adaptive(sdf, &adaptive, progress).map(|(m, stats)| Meshed {
                    zero_set: ZeroSet::Surface(m),
                    stats,
                })
            } else {
                marching_squares_adaptive(sdf, &adaptive, progress).map(|(c, stats)| Meshed {
                    zero_set: ZeroSet::Contour(c),
                    stats,
                })
            };
            match run {
                Ok(meshed) => meshed,
                Err(over) if dense_ok => {
                    let mut meshed = dense(sdf, g, progress);
                    meshed.stats.evaluated += over.evaluated;
                    meshed.stats.bound = over.bound;
                    meshed
                }
                Err(over) => {
                    let bound = over
                        .bound
                        .map(|b| format!(" under its slope bound {:.3}", b.slope))
                        .unwrap_or_default();
                    return Err(MeshError::Geometry(format!(
                        "the field's zero set at resolution {res} needs more than {} lattice values{bound}, the limit on the {} ({})",
                        g.max_points, ADAPTIVE_POINTS.what, ADAPTIVE_POINTS.note
                    )));
                }
            }
        }
        Meshing::Dense => dense(sdf, g, progress),
    };
    let empty = match &meshed.zero_set {
        ZeroSet::Surface(m) => m.faces.is_empty(),
        ZeroSet::Contour(c) => c.segments.is_empty(),
    };
    if empty {
        let square = if dim == 2 { "²" } else { "³" };
        return Err(MeshError::Geometry(format!(
            "the field has no zero set inside [-{e}, {e}]{square} at resolution {res}: the mesh would be empty",
            e = g.extent
        )));
    }
    Ok(meshed)
}

/// Every lattice point's value, then marching cubes or squares.
fn dense(sdf: &dyn Sdf, g: &AdaptiveOptions, progress: &mut dyn FnMut(MeshProgress)) -> Meshed {
    let res = g.resolution;
    if sdf.dim() == 3 {
        let grid = sample_grid(sdf, res, g.extent, &mut |k, _| {
            progress(MeshProgress {
                evaluated: k * (res + 1) * (res + 1),
                level: 0,
            })
        });
        let m = marching_cubes(&grid);
        Meshed {
            stats: dense_stats(res, 3, grid.values.len()),
            zero_set: ZeroSet::Surface(m),
        }
    } else {
        let v = sample_square(sdf, res, g.extent);
        let h = 2.0 * g.extent / res as f32;
        let c = marching_squares([res + 1, res + 1], [-g.extent; 2], h, &v);
        Meshed {
            stats: dense_stats(res, 2, v.len()),
            zero_set: ZeroSet::Contour(c),
        }
    }
}

/// The adaptive mesh of a 3D field at `resolution`: [`mesh_zero_set`]'s surface, and an
/// error for a 2D field.
pub fn mesh_surface(sdf: &dyn Sdf, resolution: usize) -> Result<Mesh, MeshError> {
    match mesh_zero_set(sdf, &MeshOptions::at(resolution), &mut |_| {})?.zero_set {
        ZeroSet::Surface(m) => Ok(m),
        ZeroSet::Contour(_) => Err(MeshError::Geometry(
            "a 2D field has a contour, not a surface mesh".into(),
        )),
    }
}

fn dense_stats(res: usize, dim: u32, evaluated: usize) -> AdaptiveStats {
    AdaptiveStats {
        evaluated,
        dense_points: (res + 1).pow(dim),
        bound: None,
        dense: true,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use idrag_sdf::FnSdf;

    fn ball(p: [f32; 3]) -> f32 {
        (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 0.5
    }

    #[test]
    fn a_run_past_its_value_budget_falls_back_to_dense_or_is_refused() {
        let sdf = FnSdf::new(3, ball).with_lipschitz(1.0);
        let mut opts = MeshOptions::at(64);
        opts.grid.max_points = 2_000;
        let got = mesh_zero_set(&sdf, &opts, &mut |_| {}).unwrap();
        assert!(got.stats.dense, "below 513³ the dense grid stands in");
        let want = mesh_zero_set(&sdf, &MeshOptions::dense(64), &mut |_| {}).unwrap();
        match (got.zero_set, want.zero_set) {
            (ZeroSet::Surface(a), ZeroSet::Surface(b)) => assert_eq!(a.faces, b.faces),
            _ => unreachable!(),
        }
        // Above the dense limit there is nothing to fall back on: a clear refusal,
        // before the lattice outgrows its budget.
        let mut opts = MeshOptions::at(600);
        opts.grid.max_points = 50_000;
        let mut most = 0;
        let e = mesh_zero_set(&sdf, &opts, &mut |p| most = most.max(p.evaluated)).unwrap_err();
        assert!(
            e.to_string()
                .contains("needs more than 50000 lattice values"),
            "{e}"
        );
        assert!(most <= 50_000, "{most} values evaluated");
    }
}
