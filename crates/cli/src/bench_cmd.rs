//! `idrag bench`: speed figures (never timed tests).

use crate::progress::bar;
use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand, ValueEnum};
use idrag_drag::{Constraint, Kind, Monitor, SolverSpec, Terms, solve_constraints};
use idrag_field::curvature::{curvatures, normal};
use idrag_field::reference::derivatives;
use idrag_field::{Field, NeuralField};
use idrag_mesh::{MeshOptions, chamfer};
use idrag_model::PlainMlp;
use idrag_render::Sdf;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// Dense and adaptive meshing (seconds, points evaluated) of a procedural model and a
    /// decoder, the 512² render, and signed-distance queries per second on a mesh.
    Mesh(BenchMesh),
    /// The reference edit of SPEC §6 on a network from an npz, checked against its outputs.
    Edit(BenchEdit),
    /// Training steps of SPEC §6 (16384 samples, Lipschitz term, two Adams).
    Train(BenchTrain),
    /// Time per point of value, gradient, Hessian and curvatures on both derivative paths.
    Derivatives(BenchDerivatives),
    /// Drags with ground truth on procedural models: feature errors, Chamfer, time.
    Drag(crate::bench_drag::BenchDrag),
}

#[derive(Args, Debug)]
pub struct BenchDerivatives {
    #[arg(long, default_value_t = 3)]
    pub dim: usize,
    #[arg(long, default_value_t = 256)]
    pub hidden: usize,
    #[arg(long, default_value_t = 4)]
    pub layers: usize,
    /// Points per call.
    #[arg(long, default_value_t = 256)]
    pub points: usize,
    #[arg(long, default_value_t = 5)]
    pub repeats: usize,
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct BenchMesh {
    /// The mesh for distance queries.
    #[arg(long, default_value = "tests/data/meshes/stanford-bunny.obj")]
    pub mesh: PathBuf,
    #[arg(long, default_value_t = 200_000)]
    pub queries: usize,
    /// The procedural model to mesh.
    #[arg(long, default_value = "table")]
    pub model: String,
    /// The decoder to mesh, and its shape.
    #[arg(long, default_value = "checkpoints/tables")]
    pub checkpoint: PathBuf,
    #[arg(long, default_value_t = 0)]
    pub shape: usize,
    /// Mesh resolutions.
    #[arg(long, value_delimiter = ',', default_values_t = [128usize, 256])]
    pub resolutions: Vec<usize>,
    /// Skip the dense runs (the decoder's at 256³ takes about a minute here).
    #[arg(long)]
    pub no_dense: bool,
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct BenchEdit {
    /// Reference problem (SPEC §6): tests/data/bench/small2d_init.npz or mid3d_init.npz.
    #[arg(long, required_unless_present = "model", conflicts_with = "model")]
    pub problem: Option<PathBuf>,
    /// Instead of a problem file: build the same kind of problem on a network of
    /// this size (SIREN initialisation, seed 0; no reference outputs to compare).
    #[arg(long, value_enum)]
    pub model: Option<EditSize>,
    #[arg(long, default_value_t = 2000)]
    pub iterations: usize,
    /// Run the whole edit this many times in this process (the figures are the
    /// first run's; `edit_seconds` lists every run, to show there is no warm-up).
    #[arg(long, default_value_t = 1)]
    pub repeat: usize,
    /// Float precision (the reference outputs and JAX's figures are f32).
    #[arg(long, value_enum, default_value_t = BenchPrecision::F32)]
    pub precision: BenchPrecision,
    /// Derivative path: the hand-written kernel, burn jets (fast) or stacked autodiff (reference).
    #[arg(long, value_enum, default_value_t = EditPath::Kernel)]
    pub path: EditPath,
    #[arg(long)]
    pub json: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum EditSize {
    /// DeepSDF's 8 × 512, 3D, with `[z, x]` re-injected at layer 4.
    #[value(name = "8x512")]
    Deep,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum BenchPrecision {
    F32,
    F64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum EditPath {
    /// The hand-written jets kernel (the editor's default for decoders).
    Kernel,
    /// Forward-mode jets on burn tensors.
    Fast,
    /// Stacked burn autodiff.
    Reference,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum TrainSize {
    /// 4 × 256, 3D.
    Mid3d,
    /// DeepSDF's 8 × 512 with the latent re-injected at layer 4.
    #[value(name = "8x512")]
    Deep,
}

#[derive(Args, Debug)]
pub struct BenchTrain {
    #[arg(long, value_enum, default_value_t = TrainSize::Mid3d)]
    pub model: TrainSize,
    #[arg(long, default_value_t = 10)]
    pub steps: usize,
    /// What computes the gradients (the optimiser is burn's Adam either way).
    #[arg(long, value_enum, default_value_t = crate::commands::TrainEngine::Fused)]
    pub engine: crate::commands::TrainEngine,
    #[arg(long, value_enum, default_value_t)]
    pub device: crate::device::DeviceKind,
    #[arg(long)]
    pub json: bool,
}

pub fn bench(c: BenchCommand) -> Result<()> {
    match c {
        BenchCommand::Mesh(a) => mesh(a),
        BenchCommand::Edit(a) => edit(a),
        BenchCommand::Train(a) => train(a),
        BenchCommand::Derivatives(a) => derivatives_bench(a),
        BenchCommand::Drag(a) => crate::bench_drag::drag(a),
    }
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

fn report(json: bool, v: serde_json::Value) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else if let Some(o) = v.as_object() {
        for (k, x) in o {
            println!("{k:<28} {x}");
        }
    }
    Ok(())
}

fn mesh(a: BenchMesh) -> Result<()> {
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
    let model = crate::models::load_procedural(&a.model)?;
    let procedural = idrag_shape::ProceduralSdf::new(&model, &model.defaults());
    let fields = crate::fields::FieldArgs {
        model: a.checkpoint.display().to_string(),
        param: Vec::new(),
        params_file: None,
        shape: Some(a.shape),
        latent: None,
    };
    let loaded = crate::fields::Loaded::load(&fields)?;
    let decoder = loaded.sdf_at(&loaded.theta());
    for (name, sdf) in [
        ("procedural", &procedural as &dyn Sdf),
        ("decoder", decoder.as_ref()),
    ] {
        for &res in &a.resolutions {
            let t = Instant::now();
            let (adaptive, stats) = crate::gen_cmd::mesh_with(sdf, &MeshOptions::at(res))?;
            let secs = t.elapsed().as_secs_f64();
            let key = |k: &str| format!("{name}_{res}_{k}");
            mc.insert(key("adaptive_seconds"), serde_json::json!(secs));
            mc.insert(key("adaptive_points"), serde_json::json!(stats.evaluated));
            mc.insert(
                key("slope_bound"),
                serde_json::json!(stats.bound.map(|b| b.0)),
            );
            mc.insert(key("components"), serde_json::json!(adaptive.components()));
            if a.no_dense || sdf.dim() != 3 {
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
    report(a.json, v)
}

/// The network and problem of a reference npz (SPEC §6).
pub struct ReferenceProblem {
    pub field: NeuralField,
    pub constraints: Vec<Constraint>,
    pub arrays: std::collections::BTreeMap<String, idrag_datasets::Array>,
}

pub fn load_reference(path: &std::path::Path) -> Result<ReferenceProblem> {
    let arrays = idrag_datasets::read_npz(path)?;
    let get = |k: &str| -> Result<&idrag_datasets::Array> {
        arrays
            .get(k)
            .with_context(|| format!("`{}` has no `{k}` array", path.display()))
    };
    let mut weights = Vec::new();
    let mut biases = Vec::new();
    for i in 0.. {
        let (Some(w), Some(b)) = (arrays.get(&format!("W{i}")), arrays.get(&format!("b{i}")))
        else {
            break;
        };
        weights.push((w.shape.clone(), w.data.clone()));
        biases.push(b.data.clone());
    }
    let z0: Vec<f64> = get("z0")?.data.iter().map(|&v| v as f64).collect();
    let mlp = PlainMlp::from_reference(&weights, &biases, 30.0, z0.len())
        .with_context(|| format!("`{}`", path.display()))?;
    let field = NeuralField::new(mlp, z0.clone());
    let dim = field.dim();
    let pt = |k: &str| -> Result<Vec<f64>> {
        let a = get(k)?;
        anyhow::ensure!(
            a.data.len() == dim,
            "`{}`: `{k}` has {} numbers, the net is {dim}D",
            path.display(),
            a.data.len()
        );
        Ok(a.data.iter().map(|&v| v as f64).collect())
    };
    let (p, q, r, s) = (pt("p")?, pt("q")?, pt("r")?, pt("s")?);
    Ok(reference_problem(field, &p, &q, &r, &s, arrays))
}

/// SPEC §6's problem on `field`: drag `p → q` with curvature, pin `r` with
/// orientation, floating curvature at `s`.
fn reference_problem(
    field: NeuralField,
    p: &[f64],
    q: &[f64],
    r: &[f64],
    s: &[f64],
    arrays: std::collections::BTreeMap<String, idrag_datasets::Array>,
) -> ReferenceProblem {
    let z0 = field.theta0();
    let make = |kind: Kind, source: &[f64], target: &[f64], terms: Terms| {
        let d = &derivatives(&field, &z0, &[source.to_vec()])[0];
        let n0 = normal(&d.grad);
        Constraint {
            kind,
            source: source.to_vec(),
            target: target.to_vec(),
            terms,
            given: None,
            f0: d.value,
            tilted_n0: n0.clone(),
            n0,
            k0: curvatures(&d.grad, &d.hess),
        }
    };
    let t = |l: f64, o: f64, k: f64| Terms {
        level_set: l,
        orientation: o,
        tilt: 0.0,
        curvature: k,
        alpha: 1.0,
    };
    let constraints = vec![
        make(Kind::Drag, p, q, t(1.0, 0.0, 0.01)),
        make(Kind::Pin, r, r, t(1.0, 0.01, 0.0)),
        make(Kind::Floating, s, s, t(0.0, 0.0, 0.01)),
    ];
    ReferenceProblem {
        field,
        constraints,
        arrays,
    }
}

/// The problem of SPEC §6 on a DeepSDF-sized network: SIREN initialisation (seed
/// 0; the output bias centred on `[-1, 1]³`), `z0 ~ N(0, 0.01²)`, `p`, `r`, `s`
/// the first zero crossings along the rays
/// through mid3d's points, and `q = p + 0.05 (1, 1, 1)/√3` as there.
pub fn deep_problem() -> Result<ReferenceProblem> {
    use rand::SeedableRng;
    let cfg = idrag_model::DecoderConfig::deepsdf(3);
    let dec = cfg.init(&burn::tensor::Device::flex(), 0);
    let mut rng = rand::rngs::StdRng::seed_from_u64(0);
    let z0: Vec<f64> = (0..cfg.latent)
        .map(|_| 0.01 * idrag_model::gaussian(&mut rng))
        .collect();
    // A freshly initialised SIREN need not change sign near the origin; centre
    // its output on [-1, 1]³ (bias −= mean f over fixed points) so that it does.
    let mut mlp = dec.to_plain();
    let probe = NeuralField::new(mlp.clone(), z0.clone());
    let pts = idrag_mesh::uniform_points(512, 1.0, 3);
    let mean = pts
        .iter()
        .map(|p| probe.value(&z0, &p.map(|v| v as f64)))
        .sum::<f64>()
        / pts.len() as f64;
    if let Some(last) = mlp.layers.last_mut() {
        last.b[0] -= mean;
    }
    let field = NeuralField::new(mlp, z0.clone());
    let crossing = |dir: [f64; 3]| -> Result<Vec<f64>> {
        let value = |x: &[f64]| field.value(&z0, x);
        first_crossing(&value, &[0.0; 3], &dir, 0.05, 1.5, 0.005)
            .with_context(|| format!("the 8 × 512 network has no surface along {dir:?}"))
    };
    let p = crossing([0.348, 0.0, 0.9375])?;
    let r = crossing([0.9375, 0.3424, -0.0625])?;
    let s = crossing([0.7093, -0.1559, -0.6875])?;
    let q: Vec<f64> = p.iter().map(|v| v + 0.05 / 3f64.sqrt()).collect();
    Ok(reference_problem(field, &p, &q, &r, &s, Default::default()))
}

/// What the reference edit gives: energy per iteration, final z, final floating x, ms per step.
pub struct ReferenceRun {
    pub trace: Vec<f64>,
    pub z: Vec<f64>,
    pub x: Vec<f64>,
    pub times: Vec<f64>,
    /// The energy after the last step.
    pub final_energy: f64,
}

/// Runs the reference edit.
pub fn run_reference(
    problem: &ReferenceProblem,
    iterations: usize,
    path: EditPath,
    f32: bool,
) -> Result<ReferenceRun> {
    let path = match path {
        EditPath::Kernel => idrag_drag::DerivativePath::Kernel,
        EditPath::Fast => idrag_drag::DerivativePath::Fast,
        EditPath::Reference => idrag_drag::DerivativePath::Reference,
    };
    let solver = SolverSpec {
        iterations,
        learning_rate: 1e-3,
        steps: 1,
        stop_tolerance: None,
        stop_window: 50,
        stop_energy: None,
        stop_step: None,
        path,
        precision: if f32 {
            idrag_drag::Precision::F32
        } else {
            idrag_drag::Precision::F64
        },
    };
    let mut trace = Vec::with_capacity(iterations);
    let mut times = Vec::with_capacity(iterations);
    let mut last = Instant::now();
    let pb = bar(iterations as u64, "editing");
    let r = solve_constraints(
        &problem.field,
        problem.constraints.clone(),
        vec![],
        &solver,
        &[],
        false,
        Monitor {
            progress: &mut |i, _, e| {
                trace.push(e);
                let now = Instant::now();
                times.push((now - last).as_secs_f64() * 1e3);
                last = now;
                if i % 50 == 0 {
                    pb.set_position(i as u64);
                }
            },
            cancel: &std::sync::atomic::AtomicBool::new(false),
        },
    )?;
    pb.finish_and_clear();
    Ok(ReferenceRun {
        trace,
        z: r.theta,
        x: r.floating[2].clone(),
        times,
        final_energy: r.report.energy_after,
    })
}

/// The first point where `value` changes sign along `origin + t dir/|dir|`,
/// `t` from `from` to `to` in steps of `step`, refined by bisection.
pub(crate) fn first_crossing(
    value: &dyn Fn(&[f64]) -> f64,
    origin: &[f64],
    dir: &[f64],
    from: f64,
    to: f64,
    step: f64,
) -> Option<Vec<f64>> {
    let len = dir.iter().map(|v| v * v).sum::<f64>().sqrt();
    let at = |t: f64| -> Vec<f64> {
        origin
            .iter()
            .zip(dir)
            .map(|(o, d)| o + d / len * t)
            .collect()
    };
    let sign = |t: f64| value(&at(t)).signum();
    let (mut t, before) = (from, sign(from));
    while t < to {
        if sign(t + step) != before {
            let (mut lo, mut hi) = (t, t + step);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if sign(mid) == before {
                    lo = mid
                } else {
                    hi = mid
                }
            }
            return Some(at(0.5 * (lo + hi)));
        }
        t += step;
    }
    None
}

pub(crate) fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

fn edit(a: BenchEdit) -> Result<()> {
    let problem = match &a.problem {
        Some(p) => load_reference(p)?,
        None => deep_problem()?,
    };
    let f32 = a.precision == BenchPrecision::F32;
    let t0 = Instant::now();
    let ReferenceRun {
        trace,
        z,
        x,
        times,
        final_energy,
    } = run_reference(&problem, a.iterations, a.path, f32)?;
    let total = t0.elapsed().as_secs_f64();
    let mut edit_seconds = vec![total];
    for _ in 1..a.repeat {
        let t = Instant::now();
        run_reference(&problem, a.iterations, a.path, f32)?;
        edit_seconds.push(t.elapsed().as_secs_f64());
    }
    // SPEC §6's JAX figures for the same size (ms per step, seconds for 2000 steps).
    let l = &problem.field.mlp.layers;
    let jax = match (problem.field.dim(), l.len() - 1, l[0].fan_out) {
        (2, 4, 128) => Some((0.38, 0.61)),
        (3, 4, 256) => Some((0.94, 1.97)),
        (3, 8, 512) => Some((9.9, 16.6)),
        _ => None,
    };
    let arr = |k: &str| {
        problem
            .arrays
            .get(k)
            .map(|x| x.data.clone())
            .unwrap_or_default()
    };
    let z0 = problem.field.theta0();
    let dz = z
        .iter()
        .zip(&z0)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        .sqrt();
    // Agreement with the reference outputs (SPEC §6), where the problem has them.
    let has_ref = problem.arrays.contains_key("final_z");
    let ref_z: Vec<f64> = arr("final_z").iter().map(|&v| v as f64).collect();
    let ref_dz = ref_z
        .iter()
        .zip(&z0)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        .sqrt();
    let init_ref = arr("initial_loss").first().map(|&v| v as f64);
    let ref_trace = arr("loss_trace");
    let k = 100.min(trace.len()).min(ref_trace.len());
    let mut rel: Vec<f64> = (0..k)
        .map(|i| (trace[i] - ref_trace[i] as f64).abs() / (ref_trace[i] as f64).abs().max(1e-12))
        .collect();
    let trace_err = (k > 0).then(|| rel.iter().copied().fold(0.0, f64::max));
    let trace_median = (k > 0).then(|| median(&mut rel));
    let first = trace.first().copied().unwrap_or(f64::NAN);
    let at = |i: usize| trace.get(i).copied().unwrap_or(f64::NAN);
    let ms = median(&mut times[1..].to_vec());
    report(
        a.json,
        serde_json::json!({
            "problem": a.problem.as_ref().map_or("8x512 (built)".to_string(), |p| p.display().to_string()),
            "field": problem.field.describe(), "path": format!("{:?}", a.path).to_lowercase(), "precision": format!("{:?}", a.precision).to_lowercase(),
            "initial_energy": at(0), "reference_initial_energy": init_ref,
            "initial_energy_relative_error": init_ref.map(|r| (first - r).abs() / r.abs().max(1e-30)),
            "energy_after_10": at(10), "energy_after_100": at(100), "final_energy": final_energy,
            "trace_first_100_max_relative_error": trace_err, "trace_first_100_median_relative_error": trace_median,
            "dz": dz, "reference_dz": has_ref.then_some(ref_dz),
            "dz_relative_error": has_ref.then(|| (dz - ref_dz).abs() / ref_dz.max(1e-30)),
            "final_floating_x": x, "reference_final_floating_x": arr("final_x_float"),
            "ms_per_step_median": ms, "first_step_ms": times.first().copied().unwrap_or(f64::NAN),
            "total_seconds": total, "iterations": a.iterations, "edit_seconds": edit_seconds,
            "jax_ms_per_step": jax.map(|j| j.0), "jax_2000_steps_seconds": jax.map(|j| j.1),
        }),
    )
}

fn train(a: BenchTrain) -> Result<()> {
    use idrag_train::{Batch, Engine, FusedStep};
    let device = a.device.device(true)?;
    if a.steps == 0 {
        bail!("--steps must be at least 1");
    }
    let cfg = match a.model {
        TrainSize::Mid3d => idrag_model::DecoderConfig::new(3),
        TrainSize::Deep => idrag_model::DecoderConfig::deepsdf(3),
    };
    let mut decoder = cfg.init(&device, 0);
    let mut latents = idrag_model::Latents::new(16, cfg.latent, 0.01, &device, 1);
    let (mut ow, mut oz) = (idrag_train::adam(), idrag_train::adam());
    // 16 shapes × 1024 samples: SPEC §6's 16384 rows per step.
    let shapes: Vec<usize> = (0..16).collect();
    let samples = 1024;
    let n = shapes.len() * samples;
    let pts: Vec<f32> = (0..n * 3)
        .map(|i| ((i as f32 * 0.618).fract() * 2.0 - 1.0) * 0.9)
        .collect();
    let sdf: Vec<f32> = pts
        .chunks(3)
        .map(|p| p.iter().map(|v| v * v).sum::<f32>().sqrt() - 0.5)
        .collect();
    let batch = Batch {
        shapes: &shapes,
        samples,
        points: &pts,
        sdf: &sdf,
    };
    let mut fused = FusedStep::new(&cfg);
    let mut times = Vec::new();
    let mut loss = f64::NAN;
    for _ in 0..a.steps + 1 {
        let t = Instant::now();
        let (terms, gw, gz) = match a.engine.into() {
            Engine::Fused => fused.gradients(&decoder, &latents, batch, 0.1, 1e-4, &device),
            Engine::Burn => {
                idrag_train::burn_gradients(&decoder, &latents, batch, 0.1, 1e-4, &device)
            }
        };
        decoder = ow.step(5e-4, decoder, gw);
        latents = oz.step(1e-3, latents, gz);
        let _ = idrag_model::values(decoder.layers[0].bias.val());
        times.push(t.elapsed().as_secs_f64() * 1e3);
        loss = terms.total();
    }
    let first = times[0];
    report(
        a.json,
        serde_json::json!({
            "model": format!("{:?}", a.model), "engine": format!("{:?}", a.engine),
            "params": decoder.num_params(), "samples_per_step": n,
            "ms_per_step_median": median(&mut times[1..].to_vec()), "first_step_ms": first,
            "steps": a.steps, "last_loss": loss, "threads": rayon::current_num_threads(),
        }),
    )
}

fn derivatives_bench(a: BenchDerivatives) -> Result<()> {
    let cfg = idrag_model::DecoderConfig::new(a.dim)
        .with_hidden(a.hidden)
        .with_layers(a.layers);
    cfg.validate()?;
    let dec = cfg.init(&burn::tensor::Device::flex(), 0);
    let field = NeuralField::new(dec.to_plain(), vec![0.01; cfg.latent]);
    let pts: Vec<Vec<f64>> = (0..a.points)
        .map(|i| {
            (0..a.dim)
                .map(|c| ((i * 7 + c * 3) as f64 * 0.618).fract() - 0.5)
                .collect()
        })
        .collect();
    let mut out = serde_json::Map::new();
    for (name, fast) in [("reference", false), ("fast", true)] {
        let mut times = Vec::new();
        for _ in 0..a.repeats {
            let t = Instant::now();
            let p = idrag_field::probe_by(&field, &field.theta0(), &pts, fast);
            std::hint::black_box(p);
            times.push(t.elapsed().as_secs_f64() * 1e6 / a.points as f64);
        }
        out.insert(
            format!("{name}_us_per_point"),
            serde_json::json!(median(&mut times)),
        );
    }
    out.insert("field".into(), serde_json::json!(field.describe()));
    out.insert("points_per_call".into(), serde_json::json!(a.points));
    report(a.json, serde_json::Value::Object(out))
}
