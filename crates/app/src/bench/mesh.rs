//! `idrag bench mesh`: dense against adaptive meshing (seconds, points evaluated,
//! components, Chamfer between the two) of a procedural model and a decoder, their
//! 512² renders, and signed-distance queries per second on a mesh.

use crate::source::{ModelSource, load_procedural, open_editable};
use crate::{Context, Result};
use idrag_mesh::{MeshOptions, ZeroSet, chamfer};
use idrag_sdf::Sdf;
use std::path::PathBuf;
use std::time::Instant;

/// What the mesh benchmark measures.
#[derive(Clone, Debug)]
pub struct MeshBenchOptions {
    /// The mesh for distance queries.
    pub mesh: PathBuf,
    pub queries: usize,
    /// The procedural model to mesh.
    pub model: String,
    /// The decoder to mesh, and its shape.
    pub checkpoint: PathBuf,
    pub shape: usize,
    pub resolutions: Vec<usize>,
    /// Skip the dense runs.
    pub no_dense: bool,
}

/// The steepest slope `|Δf|/h` along the edges of a sampled grid: what a measured
/// bound of the adaptive mesher has to cover at that resolution.
fn lattice_slope(g: &idrag_mesh::Grid) -> f32 {
    let [n0, n1, n2] = g.n;
    let mut slope = 0.0f32;
    for k in 0..n2 {
        for j in 0..n1 {
            for i in 0..n0 {
                let v = g.values[g.index(i, j, k)];
                for (di, dj, dk) in [(1, 0, 0), (0, 1, 0), (0, 0, 1)] {
                    if i + di < n0 && j + dj < n1 && k + dk < n2 {
                        let d = (g.values[g.index(i + di, j + dj, k + dk)] - v).abs();
                        if d.is_finite() {
                            slope = slope.max(d / g.spacing);
                        }
                    }
                }
            }
        }
    }
    slope
}

/// Runs the mesh benchmark.
pub fn mesh_bench(a: &MeshBenchOptions) -> Result<serde_json::Value> {
    let (mut m, _) = idrag_mesh::Mesh::load_obj(&a.mesh)
        .with_context(|| format!("--mesh `{}`", a.mesh.display()))?;
    m.normalise_unit_ball()?;
    let t = Instant::now();
    let sd = idrag_mesh::MeshDistance::new(&m);
    let build = t.elapsed().as_secs_f64();
    let pts = idrag_mesh::uniform_points(a.queries, 1.0, 1);
    let t = Instant::now();
    let d = sd.signed_distances(&pts);
    let secs = t.elapsed().as_secs_f64();
    let inside = d.iter().filter(|v| **v < 0.0).count();
    let mut mc = serde_json::Map::new();
    let model = load_procedural(&a.model)?;
    let procedural = idrag_shape::ProceduralSdf::new(&model, &model.defaults());
    let loaded = open_editable(&ModelSource::checkpoint_shape(
        a.checkpoint.display().to_string(),
        a.shape,
    ))?;
    let decoder = loaded.sdf_at(&loaded.theta());
    for (name, sdf) in [
        ("procedural", &procedural as &dyn Sdf),
        ("decoder", decoder.as_ref()),
    ] {
        for &res in &a.resolutions {
            let t = Instant::now();
            let meshed = idrag_mesh::mesh_zero_set(sdf, &MeshOptions::at(res), &mut |_| {})?;
            let secs = t.elapsed().as_secs_f64();
            let stats = meshed.stats;
            let key = |k: &str| format!("{name}_{res}_{k}");
            mc.insert(key("adaptive_seconds"), serde_json::json!(secs));
            mc.insert(key("adaptive_points"), serde_json::json!(stats.evaluated));
            mc.insert(
                key("slope_bound"),
                serde_json::json!(stats.bound.map(|b| b.slope)),
            );
            let adaptive = match meshed.zero_set {
                ZeroSet::Surface(m) => m,
                ZeroSet::Contour(c) => {
                    mc.insert(key("components"), serde_json::json!(c.loops.len()));
                    continue;
                }
            };
            mc.insert(key("components"), serde_json::json!(adaptive.components()));
            if a.no_dense {
                continue;
            }
            let t = Instant::now();
            let grid = idrag_mesh::sample_grid(sdf, res, 1.0, &mut |_, _| {});
            let dense = idrag_mesh::marching_cubes(&grid);
            mc.insert(
                key("dense_seconds"),
                serde_json::json!(t.elapsed().as_secs_f64()),
            );
            mc.insert(key("dense_points"), serde_json::json!(grid.values.len()));
            mc.insert(
                key("dense_components"),
                serde_json::json!(dense.components()),
            );
            mc.insert(
                key("dense_lattice_slope"),
                serde_json::json!(lattice_slope(&grid)),
            );
            mc.insert(
                key("chamfer_adaptive_dense"),
                serde_json::json!(chamfer(&adaptive, &dense, 30_000, 0).chamfer_l1),
            );
        }
        if sdf.dim() == 3 {
            let t = Instant::now();
            let img = idrag_render::picture(sdf, &idrag_render::Camera::default(), 512, 512);
            mc.insert(
                format!("{name}_render_512_seconds"),
                serde_json::json!(t.elapsed().as_secs_f64()),
            );
            drop(img);
        }
    }
    let mut v = serde_json::json!({
        "mesh": a.mesh, "faces": m.faces.len(), "bvh_build_seconds": build,
        "queries": a.queries, "queries_per_second": a.queries as f64 / secs, "inside_fraction": inside as f64 / a.queries as f64,
        "threads": rayon::current_num_threads(),
    });
    v.as_object_mut().expect("object").extend(mc);
    Ok(v)
}
