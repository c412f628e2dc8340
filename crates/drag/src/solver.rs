//! The solver: Adam on θ (and on the floating points) from θ₀ (SPEC §3), with
//! parameters kept in their ranges, frozen parameters, an optional stopping rule,
//! and multi-step drags.

use crate::DragError;
use crate::constraint::{Constraint, Kind, resolve};
use crate::energy::TermValues;
use crate::path::{At, EditField};
use crate::spec::{EditSpec, SolverSpec};
use idrag_field::Field;
use serde::Serialize;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Adam's moments for a vector (β₁ 0.9, β₂ 0.999, ε 1e-8, as Optax).
struct Adam {
    m: Vec<f64>,
    v: Vec<f64>,
    t: i32,
}

impl Adam {
    fn new(n: usize) -> Adam {
        Adam {
            m: vec![0.0; n],
            v: vec![0.0; n],
            t: 0,
        }
    }
    fn step(&mut self, x: &mut [f64], g: &[f64], lr: f64) {
        self.t += 1;
        let (b1, b2) = (0.9f64, 0.999f64);
        let (c1, c2) = (1.0 - b1.powi(self.t), 1.0 - b2.powi(self.t));
        for i in 0..x.len() {
            self.m[i] = b1 * self.m[i] + (1.0 - b1) * g[i];
            self.v[i] = b2 * self.v[i] + (1.0 - b2) * g[i] * g[i];
            x[i] -= lr * (self.m[i] / c1) / ((self.v[i] / c2).sqrt() + 1e-8);
        }
    }
}

/// Why the solver stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// All iterations ran.
    Iterations,
    /// The relative tolerance fired (`stop_tolerance` over `stop_window`).
    Converged,
    /// The energy reached `stop_energy`.
    EnergyThreshold,
    /// No parameter moved by more than `stop_step` in an iteration.
    SmallStep,
    /// The caller asked the solver to stop ([`SolveOptions::cancel`]); θ is where it was then.
    Cancelled,
}

/// One constraint in the report.
#[derive(Clone, Debug, Serialize)]
pub struct ConstraintReport {
    pub kind: Kind,
    pub source: Vec<f64>,
    pub target: Vec<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub given: Option<Vec<f64>>,
    pub weights: TermValues,
    pub terms_before: TermValues,
    pub terms_after: TermValues,
    /// `|f(θ, q)|` for drags and pins; for floating points, the distance moved.
    pub residual: f64,
    /// Floating points: where the point ended.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub final_position: Option<Vec<f64>>,
    pub curvature_target: Vec<f64>,
    pub curvature_before: Vec<f64>,
    pub curvature_after: Vec<f64>,
}

/// `report.json`.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    pub field: String,
    pub baseline: bool,
    pub parameter_names: Vec<String>,
    pub theta0: Vec<f64>,
    pub theta: Vec<f64>,
    pub frozen: Vec<String>,
    pub energy_before: f64,
    pub energy_after: f64,
    pub iterations: usize,
    pub steps: usize,
    pub stop_reason: StopReason,
    pub stop_tolerance: Option<f64>,
    /// `reference` (stacked autodiff), `fast` (jets on burn tensors) or `kernel`.
    pub path: &'static str,
    /// `f32` or `f64`.
    pub precision: &'static str,
    pub seconds: f64,
    pub notes: Vec<String>,
    pub constraints: Vec<ConstraintReport>,
    /// The energy every `energy_trace_every` iterations (of the last step), at most
    /// [`idrag_limits::ENERGY_TRACE`] entries.
    pub energy_trace: Vec<f64>,
    pub energy_trace_every: usize,
}

/// The edited parameters and the report.
#[derive(Clone, Debug)]
pub struct EditResult {
    pub theta: Vec<f64>,
    pub constraints: Vec<Constraint>,
    pub floating: Vec<Vec<f64>>,
    pub report: Report,
}

/// Which terms an edit optimises.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Method {
    /// Every term of the edit file (SPEC §3).
    #[default]
    Full,
    /// Level-set terms only: libfive's drag, the paper's comparison.
    Baseline,
}

impl Method {
    /// The baseline when `baseline` is set (a front end's `--baseline` flag).
    pub fn baseline_if(baseline: bool) -> Method {
        if baseline {
            Method::Baseline
        } else {
            Method::Full
        }
    }
}

/// How a solve runs beside what its edit file says: the method, who is told
/// (iteration, of, energy) at every iteration, and the flag that stops it at the
/// next one (an interactive editor's cancel button; the result then has
/// [`StopReason::Cancelled`]).
#[derive(Default)]
pub struct SolveOptions<'a> {
    pub method: Method,
    pub progress: Option<&'a mut dyn FnMut(usize, usize, f64)>,
    pub cancel: Option<&'a AtomicBool>,
}

impl SolveOptions<'_> {
    /// The baseline, quietly.
    pub fn baseline() -> Self {
        SolveOptions {
            method: Method::Baseline,
            ..Default::default()
        }
    }
}

/// Constraints already resolved (see [`resolve`]; e.g. a reference problem whose
/// targets are given), with the solver settings and the frozen parameters.
pub struct Problem {
    pub constraints: Vec<Constraint>,
    /// What resolving the constraints changed, for the report.
    pub notes: Vec<String>,
    pub solver: SolverSpec,
    pub freeze: Vec<String>,
}

/// Runs an edit on `field` from its θ₀.
pub fn solve<F: EditField>(
    field: &F,
    spec: &EditSpec,
    options: SolveOptions<'_>,
) -> Result<EditResult, DragError> {
    let (constraints, notes) = resolve(field, spec)?;
    let problem = Problem {
        constraints,
        notes,
        solver: spec.solver.clone(),
        freeze: spec.freeze.clone(),
    };
    solve_constraints(field, problem, options)
}

/// Checks an edit without running it: its constraints (points on the surface, of
/// the model's dimension, weights), the frozen names and the solver settings. An
/// interactive editor refuses a bad edit with this before starting a solve.
pub fn check<F: Field>(field: &F, spec: &EditSpec) -> Result<(), DragError> {
    resolve(field, spec)?;
    frozen_mask(&field.theta_names(), &spec.freeze)?;
    check_solver(&spec.solver)
}

fn check_solver(s: &SolverSpec) -> Result<(), DragError> {
    let bad = |at: &str, message: String| DragError::Constraint {
        at: format!("solver.{at}"),
        message,
    };
    idrag_limits::ITERATIONS
        .check("iterations", s.iterations)
        .map_err(|e| bad("iterations", e.to_string()))?;
    idrag_limits::STEPS
        .check("steps", s.steps)
        .map_err(|e| bad("steps", e.to_string()))?;
    if s.iterations * s.steps > idrag_limits::ITERATIONS.max as usize {
        return Err(bad(
            "steps",
            format!(
                "iterations × steps = {} is more than {}, the limit on the {}",
                s.iterations * s.steps,
                idrag_limits::ITERATIONS.max,
                idrag_limits::ITERATIONS.what
            ),
        ));
    }
    for (name, v) in [
        ("stop_tolerance", s.stop_tolerance),
        ("stop_energy", s.stop_energy),
        ("stop_step", s.stop_step),
    ] {
        if let Some(v) = v
            && !(v.is_finite() && v >= 0.0)
        {
            return Err(bad(name, format!("must be a number ≥ 0, not {v}")));
        }
    }
    if !(s.learning_rate > 0.0 && s.learning_rate.is_finite()) {
        return Err(bad(
            "learning_rate",
            format!("must be a positive number, not {}", s.learning_rate),
        ));
    }
    Ok(())
}

/// The energy every `every` iterations, decimated to at most
/// [`idrag_limits::ENERGY_TRACE`] entries: when it is full, every other entry goes and
/// the stride doubles.
#[derive(Clone, Debug)]
struct Trace {
    every: usize,
    values: Vec<f64>,
}

impl Trace {
    fn new() -> Trace {
        Trace {
            every: 10,
            values: Vec::new(),
        }
    }
    fn record(&mut self, iteration: usize, energy: f64) {
        if !iteration.is_multiple_of(self.every) {
            return;
        }
        if self.values.len() == idrag_limits::ENERGY_TRACE.max as usize {
            self.values = self.values.iter().step_by(2).copied().collect();
            self.every *= 2;
            if !iteration.is_multiple_of(self.every) {
                return;
            }
        }
        self.values.push(energy);
    }
}

/// Which parameters `freeze` names; an unknown name is an error that lists the real ones.
fn frozen_mask(names: &[String], freeze: &[String]) -> Result<Vec<bool>, DragError> {
    let mut frozen = vec![false; names.len()];
    for f in freeze {
        let i = names
            .iter()
            .position(|n| n == f)
            .ok_or_else(|| DragError::Constraint {
                at: "freeze".into(),
                message: format!(
                    "`{f}` is not a parameter of this model (it has: {})",
                    names.join(", ")
                ),
            })?;
        frozen[i] = true;
    }
    Ok(frozen)
}

/// Runs the solver on a resolved problem.
pub fn solve_constraints<F: EditField>(
    field: &F,
    problem: Problem,
    options: SolveOptions<'_>,
) -> Result<EditResult, DragError> {
    let Problem {
        constraints,
        notes,
        solver: s,
        freeze,
    } = problem;
    let s = &s;
    let baseline = options.method == Method::Baseline;
    let mut quiet = |_: usize, _: usize, _: f64| {};
    let progress = options.progress.unwrap_or(&mut quiet);
    let not_cancelled = AtomicBool::new(false);
    let cancel = options.cancel.unwrap_or(&not_cancelled);
    let started = Instant::now();
    check_solver(s)?;
    let mut engine = field.energy_path(&constraints, s, baseline)?;
    let names = field.theta_names();
    let frozen = frozen_mask(&names, &freeze)?;
    if frozen.iter().all(|f| *f) && !constraints.iter().any(|c| c.kind == Kind::Floating) {
        return Err(DragError::Constraint {
            at: "freeze".into(),
            message: if names.is_empty() {
                "the model has no parameters, so no edit can change it".into()
            } else {
                format!(
                    "freezes every parameter ({}), so nothing can move",
                    names.join(", ")
                )
            },
        });
    }
    let theta0 = field.theta0();
    let bounds = field.theta_bounds();
    let mut theta = theta0.clone();
    let mut xs: Vec<Vec<f64>> = constraints.iter().map(|c| c.target.clone()).collect();
    let before = engine.evaluate(At {
        constraints: &constraints,
        theta: &theta0,
        xs: &targets(&constraints, 1, 1),
        baseline,
        full: true,
    });
    // A point where the field is not twice differentiable (a symmetry axis, a sharp
    // edge) gives non-finite derivatives: name the constraint instead of failing later.
    for (i, c) in before.curvatures.iter().enumerate() {
        if !c.iter().all(|k| k.is_finite()) || !before.values[i].is_finite() {
            return Err(DragError::Constraint {
                at: format!("constraints[{i}]"),
                message: format!(
                    "the field's derivatives are not finite at {:?} (the surface is not twice differentiable there: a sharp edge or a symmetry axis); move the point",
                    constraints[i].target
                ),
            });
        }
    }
    let (mut iterations, mut stop_reason, mut trace) = (0, StopReason::Iterations, Trace::new());
    let mut notes = notes;
    // The lowest energy of the last step and where it was, kept in case the iterates
    // end higher than the step began (a learning rate too large for the problem).
    let mut best = (f64::INFINITY, 0, theta.clone(), xs.clone());
    let mut step_start = f64::INFINITY;
    'steps: for step in 1..=s.steps {
        // Multi-step drags: the targets move in `steps` increments (SPEC §3, Fig. 8).
        let goal = targets(&constraints, step, s.steps);
        for (i, c) in constraints.iter().enumerate() {
            if c.kind != Kind::Floating {
                xs[i] = goal[i].clone();
            }
        }
        let mut adam_theta = Adam::new(theta.len());
        let mut adam_x = Adam::new(xs.len() * field.dim());
        let mut history: Vec<f64> = Vec::new();
        trace = Trace::new();
        best.0 = f64::INFINITY;
        stop_reason = StopReason::Iterations;
        for it in 0..s.iterations {
            if cancel.load(Ordering::Relaxed) {
                stop_reason = StopReason::Cancelled;
                break 'steps;
            }
            let ev = engine.evaluate(At {
                constraints: &constraints,
                theta: &theta,
                xs: &xs,
                baseline,
                full: false,
            });
            if !ev.energy.is_finite() {
                return Err(DragError::NonFinite { iteration: it });
            }
            history.push(ev.energy);
            trace.record(it, ev.energy);
            if it == 0 {
                step_start = ev.energy;
            }
            if ev.energy < best.0 {
                best = (ev.energy, it, theta.clone(), xs.clone());
            }
            progress(
                (step - 1) * s.iterations + it,
                s.steps * s.iterations,
                ev.energy,
            );
            iterations += 1;
            if s.stop_energy.is_some_and(|e| ev.energy <= e) {
                stop_reason = StopReason::EnergyThreshold;
                break;
            }
            if let Some(tol) = s.stop_tolerance {
                let w = s.stop_window.max(1);
                if history.len() > w {
                    let old = history[history.len() - 1 - w];
                    if (old - ev.energy).abs() <= tol * old.abs().max(1e-12) {
                        stop_reason = StopReason::Converged;
                        break;
                    }
                }
            }
            let mut g = ev.grad_theta.clone();
            for (gi, f) in g.iter_mut().zip(&frozen) {
                if *f {
                    *gi = 0.0;
                }
            }
            let previous = s.stop_step.map(|_| theta.clone());
            adam_theta.step(&mut theta, &g, s.learning_rate);
            if let Some(b) = &bounds {
                for (t, (lo, hi)) in theta.iter_mut().zip(b) {
                    *t = t.clamp(*lo, *hi);
                }
            }
            for (t, (f, t0)) in theta.iter_mut().zip(frozen.iter().zip(&theta0)) {
                if *f {
                    *t = *t0;
                }
            }
            if let (Some(tol), Some(prev)) = (s.stop_step, &previous) {
                let step = largest_step(prev, &theta, bounds.as_deref());
                if step <= tol {
                    stop_reason = StopReason::SmallStep;
                    break;
                }
            }
            let mut flat: Vec<f64> = xs.iter().flatten().copied().collect();
            let gx: Vec<f64> = ev.grad_x.iter().flatten().copied().collect();
            adam_x.step(&mut flat, &gx, s.learning_rate);
            for (i, c) in constraints.iter().enumerate() {
                if c.kind == Kind::Floating {
                    let d = field.dim();
                    xs[i] = flat[i * d..(i + 1) * d].to_vec();
                }
            }
        }
    }
    let mut after = engine.evaluate(At {
        constraints: &constraints,
        theta: &theta,
        xs: &xs,
        baseline,
        full: true,
    });
    if after.energy > step_start && best.0 < after.energy {
        notes.push(format!(
            "the iterations ended at E = {:.3e}, above the step's start ({step_start:.3e}); kept the best iterate (iteration {}, E = {:.3e}); a smaller learning_rate may do better",
            after.energy, best.1, best.0
        ));
        (theta, xs) = (best.2, best.3);
        after = engine.evaluate(At {
            constraints: &constraints,
            theta: &theta,
            xs: &xs,
            baseline,
            full: true,
        });
    }
    let reports = constraints
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let w = crate::energy::weights(c, baseline);
            let floating = c.kind == Kind::Floating;
            ConstraintReport {
                kind: c.kind,
                source: c.source.clone(),
                target: c.target.clone(),
                given: c.given.clone(),
                weights: TermValues {
                    level_set: w[0],
                    orientation: w[1],
                    tilt: w[2],
                    curvature: w[3],
                },
                terms_before: before.terms[i].clone(),
                terms_after: after.terms[i].clone(),
                residual: if floating {
                    xs[i]
                        .iter()
                        .zip(&c.source)
                        .map(|(a, b)| (a - b).powi(2))
                        .sum::<f64>()
                        .sqrt()
                } else {
                    after.values[i].abs()
                },
                final_position: floating.then(|| xs[i].clone()),
                curvature_target: c.k0.iter().map(|k| k * c.terms.alpha).collect(),
                curvature_before: before.curvatures[i].clone(),
                curvature_after: after.curvatures[i].clone(),
            }
        })
        .collect();
    let report = Report {
        field: field.describe(),
        baseline,
        parameter_names: names,
        theta0,
        theta: theta.clone(),
        frozen: freeze.to_vec(),
        energy_before: before.energy,
        energy_after: after.energy,
        iterations,
        steps: s.steps,
        stop_reason,
        stop_tolerance: s.stop_tolerance,
        path: engine.name(),
        precision: engine.precision(),
        seconds: started.elapsed().as_secs_f64(),
        notes,
        constraints: reports,
        energy_trace: trace.values,
        energy_trace_every: trace.every,
    };
    Ok(EditResult {
        theta,
        constraints,
        floating: xs,
        report,
    })
}

/// The largest parameter change from `a` to `b`, each as a fraction of its range
/// (absolute without ranges).
fn largest_step(a: &[f64], b: &[f64], bounds: Option<&[(f64, f64)]>) -> f64 {
    a.iter()
        .zip(b)
        .enumerate()
        .map(|(i, (x, y))| {
            let range = bounds.map_or(1.0, |b| (b[i].1 - b[i].0).max(1e-300));
            (y - x).abs() / range
        })
        .fold(0.0, f64::max)
}

/// The evaluation points at step `k` of `steps`: `p + (q − p) k / steps`.
fn targets(constraints: &[Constraint], k: usize, steps: usize) -> Vec<Vec<f64>> {
    let t = k as f64 / steps as f64;
    constraints
        .iter()
        .map(|c| {
            c.source
                .iter()
                .zip(&c.target)
                .map(|(p, q)| p + (q - p) * t)
                .collect()
        })
        .collect()
}
