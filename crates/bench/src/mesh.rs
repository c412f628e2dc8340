//! `idrag bench mesh`: dense against adaptive meshing (seconds, points evaluated,
//! components, Chamfer between the two) of a procedural model and a decoder, their
//! 512² renders, and signed-distance queries per second on a mesh.

use idrag_app::source::{ModelSource, load_procedural, open_editable};
use idrag_app::{Context, Result};
use idrag_mesh::{MeshOptions, ZeroSet, chamfer};
use idrag_sdf::Sdf;
use serde::Serialize;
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

/// One field meshed at one resolution.
#[derive(Clone, Debug, Default, Serialize)]
pub struct MeshRun {
    pub adaptive_seconds: f64,
    /// Field values the adaptive mesher asked for.
    pub adaptive_points: usize,
    /// The slope bound the adaptive mesher measured and used, if any.
    pub slope_bound: Option<f32>,
    pub components: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dense_seconds: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dense_points: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dense_components: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dense_lattice_slope: Option<f32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub chamfer_adaptive_dense: Option<f64>,
}

/// What [`mesh_bench`] measured. As JSON, each field's runs and render appear as
/// flat keys `FIELD_RES_NAME` and `FIELD_render_512_seconds` (`decoder_128_adaptive_seconds`).
#[derive(Clone, Debug)]
pub struct MeshBench {
    pub mesh: PathBuf,
    pub faces: usize,
    pub bvh_build_seconds: f64,
    pub queries: usize,
    pub queries_per_second: f64,
    pub inside_fraction: f64,
    pub threads: usize,
    /// `(field, resolution, run)`, the field `procedural` or `decoder`.
    pub runs: Vec<(&'static str, usize, MeshRun)>,
    /// `(field, seconds)` of a 512² picture (3D fields).
    pub renders: Vec<(&'static str, f64)>,
}

impl Serialize for MeshBench {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        use serde::ser::{Error, SerializeMap};
        let mut map = s.serialize_map(None)?;
        map.serialize_entry("mesh", &self.mesh)?;
        map.serialize_entry("faces", &self.faces)?;
        map.serialize_entry("bvh_build_seconds", &self.bvh_build_seconds)?;
        map.serialize_entry("queries", &self.queries)?;
        map.serialize_entry("queries_per_second", &self.queries_per_second)?;
        map.serialize_entry("inside_fraction", &self.inside_fraction)?;
        map.serialize_entry("threads", &self.threads)?;
        for (name, res, run) in &self.runs {
            let fields = match serde_json::to_value(run).map_err(S::Error::custom)? {
                serde_json::Value::Object(fields) => fields,
                _ => return Err(S::Error::custom("a mesh run is not a JSON object")),
            };
            for (k, v) in fields {
                map.serialize_entry(&format!("{name}_{res}_{k}"), &v)?;
            }
        }
        for (name, secs) in &self.renders {
            map.serialize_entry(&format!("{name}_render_512_seconds"), secs)?;
        }
        map.end()
    }
}

/// Runs the mesh benchmark.
pub fn mesh_bench(a: &MeshBenchOptions) -> Result<MeshBench> {
    let (mut m, _) = idrag_mesh::Mesh::load_obj(&a.mesh)
        .with_context(|| format!("mesh `{}`", a.mesh.display()))?;
    m.normalise_unit_ball()?;
    let t = Instant::now();
    let sd = idrag_mesh::MeshDistance::new(&m);
    let build = t.elapsed().as_secs_f64();
    let pts = idrag_mesh::uniform_points(a.queries, 1.0, 1);
    let t = Instant::now();
    let d = sd.signed_distances(&pts);
    let secs = t.elapsed().as_secs_f64();
    let inside = d.iter().filter(|v| **v < 0.0).count();
    let (mut runs, mut renders) = (Vec::new(), Vec::new());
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
            let mut run = MeshRun {
                adaptive_seconds: t.elapsed().as_secs_f64(),
                adaptive_points: meshed.stats.evaluated,
                slope_bound: meshed.stats.bound.map(|b| b.slope),
                ..Default::default()
            };
            let adaptive = match meshed.zero_set {
                ZeroSet::Surface(m) => m,
                ZeroSet::Contour(c) => {
                    run.components = c.loops.len();
                    runs.push((name, res, run));
                    continue;
                }
            };
            run.components = adaptive.components();
            if !a.no_dense {
                let t = Instant::now();
                let grid = idrag_mesh::sample_grid(sdf, res, 1.0, &mut |_, _| {});
                let dense = idrag_mesh::marching_cubes(&grid);
                run.dense_seconds = Some(t.elapsed().as_secs_f64());
                run.dense_points = Some(grid.values.len());
                run.dense_components = Some(dense.components());
                run.dense_lattice_slope = Some(lattice_slope(&grid));
                run.chamfer_adaptive_dense =
                    Some(chamfer(&adaptive, &dense, idrag_mesh::Sampling::DEFAULT).chamfer_l1);
            }
            runs.push((name, res, run));
        }
        if sdf.dim() == 3 {
            let t = Instant::now();
            let img = idrag_render::picture(sdf, &idrag_render::Camera::default(), 512, 512);
            renders.push((name, t.elapsed().as_secs_f64()));
            drop(img);
        }
    }
    Ok(MeshBench {
        mesh: a.mesh.clone(),
        faces: m.faces.len(),
        bvh_build_seconds: build,
        queries: a.queries,
        queries_per_second: a.queries as f64 / secs,
        inside_fraction: inside as f64 / a.queries as f64,
        threads: rayon::current_num_threads(),
        runs,
        renders,
    })
}
