//! The reference edit (`idrag bench edit`; docs/method.md, "Reference problems"): a drag with curvature, a pin
//! with orientation and a floating curvature constraint on a network from a problem
//! file (with its reference outputs) or on a DeepSDF-sized network built here.

use super::median;
use idrag_app::{Context, Result, invalid};
use idrag_drag::{
    Constraint, DerivativePath, Kind, Precision, Problem, SolveOptions, SolverSpec, Terms,
    solve_constraints,
};
use idrag_field::curvature::{curvatures, normal};
use idrag_field::reference::derivatives;
use idrag_field::{Field, NeuralField};
use idrag_model::PlainMlp;
use idrag_sdf::first_sign_change;
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

/// The network and problem of a reference npz (docs/method.md, "Reference problems").
pub struct ReferenceProblem {
    pub field: NeuralField,
    pub constraints: Vec<Constraint>,
    pub arrays: std::collections::BTreeMap<String, idrag_datasets_gen::Array>,
}

pub fn load_reference(path: &std::path::Path) -> Result<ReferenceProblem> {
    let arrays = idrag_datasets_gen::read_npz(path)?;
    let get = |k: &str| -> Result<&idrag_datasets_gen::Array> {
        match arrays.get(k) {
            Some(a) => Ok(a),
            None => invalid!("`{}` has no `{k}` array", path.display()),
        }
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
        if a.data.len() != dim {
            return invalid!(
                "`{}`: `{k}` has {} numbers, the net is {dim}D",
                path.display(),
                a.data.len()
            );
        }
        Ok(a.data.iter().map(|&v| v as f64).collect())
    };
    let (p, q, r, s) = (pt("p")?, pt("q")?, pt("r")?, pt("s")?);
    Ok(reference_problem(field, &p, &q, &r, &s, arrays))
}

/// The reference problem on `field`: drag `p → q` with curvature, pin `r` with
/// orientation, floating curvature at `s`.
fn reference_problem(
    field: NeuralField,
    p: &[f64],
    q: &[f64],
    r: &[f64],
    s: &[f64],
    arrays: std::collections::BTreeMap<String, idrag_datasets_gen::Array>,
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
        alpha: idrag_drag::Alpha::Scale(1.0),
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

/// The reference problem on a DeepSDF-sized network: SIREN initialisation (seed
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
        match first_sign_change(&value, &[0.0; 3], &dir, 0.05, 1.5, 0.005) {
            Some(p) => Ok(p),
            None => invalid!("the 8 × 512 network has no surface along {dir:?}"),
        }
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
    path: DerivativePath,
    precision: Precision,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<ReferenceRun> {
    // docs/method.md: Adam at 1e-3 for a fixed number of iterations, no stopping rule.
    let solver = SolverSpec {
        method: idrag_drag::Optimizer::Adam,
        iterations: Some(iterations),
        path,
        precision,
        ..Default::default()
    };
    let mut trace = Vec::with_capacity(iterations);
    let mut times = Vec::with_capacity(iterations);
    let mut last = Instant::now();
    let resolved = Problem {
        constraints: problem.constraints.clone(),
        notes: vec![],
        solver,
        freeze: vec![],
        latent_prior: None,
    };
    let mut tell = |i: usize, _: usize, e: f64| {
        trace.push(e);
        let now = Instant::now();
        times.push((now - last).as_secs_f64() * 1e3);
        last = now;
        if i.is_multiple_of(50) {
            progress(i, iterations);
        }
    };
    let options = SolveOptions {
        progress: Some(&mut tell),
        ..Default::default()
    };
    let r = solve_constraints(&problem.field, resolved, options)?;
    Ok(ReferenceRun {
        trace,
        z: r.theta,
        x: r.floating[2].clone(),
        times,
        final_energy: r.report.energy_after,
    })
}

/// What the reference-edit benchmark runs.
#[derive(Clone, Debug)]
pub struct EditBenchOptions {
    /// A reference problem file (docs/method.md, "Reference problems"); `None`: the 8 × 512 problem built here.
    pub problem: Option<PathBuf>,
    pub iterations: usize,
    /// Runs of the whole edit in this process (the figures are the first run's).
    pub repeat: usize,
    pub precision: Precision,
    pub path: DerivativePath,
}

/// Runs the reference edit (docs/method.md, "Reference problems") and compares it with the problem's reference
/// outputs and JAX's figures; `progress` gets (iteration, of) of the first run.
pub fn edit_bench(
    a: &EditBenchOptions,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<EditBench> {
    let problem = match &a.problem {
        Some(p) => load_reference(p)?,
        None => deep_problem()?,
    };
    let t0 = Instant::now();
    let ReferenceRun {
        trace,
        z,
        x,
        times,
        final_energy,
    } = run_reference(&problem, a.iterations, a.path, a.precision, progress)?;
    let total = t0.elapsed().as_secs_f64();
    let mut edit_seconds = vec![total];
    for _ in 1..a.repeat {
        let t = Instant::now();
        run_reference(&problem, a.iterations, a.path, a.precision, &mut |_, _| {})?;
        edit_seconds.push(t.elapsed().as_secs_f64());
    }
    // The JAX implementation's figures for the same size (ms per step, seconds for 2000 steps).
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
    let from_z0 = |z: &[f64]| {
        z.iter()
            .zip(&z0)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let dz = from_z0(&z);
    // Agreement with the reference outputs (docs/method.md, "Reference problems"), where the problem has them.
    let has_ref = problem.arrays.contains_key("final_z");
    let ref_z: Vec<f64> = arr("final_z").iter().map(|&v| v as f64).collect();
    let ref_dz = from_z0(&ref_z);
    let init_ref = arr("initial_loss").first().map(|&v| v as f64);
    let ref_trace = arr("loss_trace");
    let k = 100.min(trace.len()).min(ref_trace.len());
    let rel: Vec<f64> = (0..k)
        .map(|i| (trace[i] - ref_trace[i] as f64).abs() / (ref_trace[i] as f64).abs().max(1e-12))
        .collect();
    let trace_err = (k > 0).then(|| rel.iter().copied().fold(0.0, f64::max));
    let trace_median = (k > 0).then(|| median(&rel));
    let first = trace.first().copied().unwrap_or(f64::NAN);
    let at = |i: usize| trace.get(i).copied().unwrap_or(f64::NAN);
    let ms = median(&times[1..]);
    Ok(EditBench {
        problem: a
            .problem
            .as_ref()
            .map_or("8x512 (built)".to_string(), |p| p.display().to_string()),
        field: problem.field.describe(),
        path: format!("{:?}", a.path).to_lowercase(),
        precision: format!("{:?}", a.precision).to_lowercase(),
        initial_energy: at(0),
        reference_initial_energy: init_ref,
        initial_energy_relative_error: init_ref.map(|r| (first - r).abs() / r.abs().max(1e-30)),
        energy_after_10: at(10),
        energy_after_100: at(100),
        final_energy,
        trace_first_100_max_relative_error: trace_err,
        trace_first_100_median_relative_error: trace_median,
        dz,
        reference_dz: has_ref.then_some(ref_dz),
        dz_relative_error: has_ref.then(|| (dz - ref_dz).abs() / ref_dz.max(1e-30)),
        final_floating_x: x,
        reference_final_floating_x: arr("final_x_float"),
        ms_per_step_median: ms,
        first_step_ms: times.first().copied().unwrap_or(f64::NAN),
        total_seconds: total,
        iterations: a.iterations,
        edit_seconds,
        jax_ms_per_step: jax.map(|j| j.0),
        jax_2000_steps_seconds: jax.map(|j| j.1),
    })
}

/// What [`edit_bench`] measured, beside the problem's reference outputs (docs/method.md, "Reference problems")
/// and JAX's figures for a network of the same size.
#[derive(Clone, Debug, Serialize)]
pub struct EditBench {
    pub problem: String,
    pub field: String,
    pub path: String,
    pub precision: String,
    pub initial_energy: f64,
    pub reference_initial_energy: Option<f64>,
    pub initial_energy_relative_error: Option<f64>,
    pub energy_after_10: f64,
    pub energy_after_100: f64,
    pub final_energy: f64,
    pub trace_first_100_max_relative_error: Option<f64>,
    pub trace_first_100_median_relative_error: Option<f64>,
    /// `|z − z₀|` after the edit.
    pub dz: f64,
    pub reference_dz: Option<f64>,
    pub dz_relative_error: Option<f64>,
    pub final_floating_x: Vec<f64>,
    pub reference_final_floating_x: Vec<f32>,
    pub ms_per_step_median: f64,
    pub first_step_ms: f64,
    pub total_seconds: f64,
    pub iterations: usize,
    pub edit_seconds: Vec<f64>,
    pub jax_ms_per_step: Option<f64>,
    pub jax_2000_steps_seconds: Option<f64>,
}
