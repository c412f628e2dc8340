//! The solver: Levenberg–Marquardt on the residuals or Adam on the energy, over θ
//! and the floating points from θ₀ (docs/method.md, "Energies"), with parameters kept in their ranges,
//! frozen parameters, stopping rules and drags solved in increments (continuation),
//! behind one steerable [`Solver`].

use crate::DragError;
use crate::adam::Adam;
use crate::constraint::{Constraint, Kind, resolve};
use crate::energy::{Evaluation, Residuals, TermValues};
use crate::path::{At, EditField, EnergyPath};
pub use crate::report::{ConstraintReport, EditResult, Report, StopReason};
use crate::report::{FAR_FROM_TRAINING, bounds_in_the_way, constraints_off};
use crate::spec::{EditSpec, Optimizer, SolverSpec};
use idrag_field::Field;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Which terms an edit optimises.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Method {
    /// Every term of the edit file (docs/method.md, "Energies").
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
    pub latent_prior: Option<crate::spec::LatentPriorSpec>,
}

impl Problem {
    /// An edit file's problem on `field`: its constraints resolved at θ₀.
    pub fn resolve<F: Field>(field: &F, spec: &EditSpec) -> Result<Problem, DragError> {
        let (constraints, notes) = resolve(field, spec)?;
        Ok(Problem {
            constraints,
            notes,
            solver: spec.solver.clone(),
            freeze: spec.freeze.clone(),
            latent_prior: spec.latent_prior.clone(),
        })
    }
}

/// Runs an edit on `field` from its θ₀.
pub fn solve<F: EditField>(
    field: &F,
    spec: &EditSpec,
    options: SolveOptions<'_>,
) -> Result<EditResult, DragError> {
    solve_constraints(field, Problem::resolve(field, spec)?, options)
}

/// Checks an edit without running it: its constraints (points on the surface, of
/// the model's dimension, weights), the frozen names and the solver settings. An
/// interactive editor refuses a bad edit with this before starting a solve.
pub fn check<F: Field>(field: &F, spec: &EditSpec) -> Result<(), DragError> {
    resolve(field, spec)?;
    movable_mask(&field.theta_names(), &spec.freeze)?;
    Prior::of(field, spec.latent_prior.as_ref())?;
    spec.solver.validate()
}

/// The latent prior's residuals `√w (θ_k − c_k) / σ_k`, one per θ entry.
struct Prior {
    centre: Vec<f64>,
    /// `√w / σ_k`.
    scale: Vec<f64>,
}

impl Prior {
    fn of<F: Field>(
        field: &F,
        spec: Option<&crate::spec::LatentPriorSpec>,
    ) -> Result<Option<Prior>, DragError> {
        let Some(spec) = spec else {
            return Ok(None);
        };
        let bad = |message: String| DragError::Constraint {
            at: "latent_prior".into(),
            message,
        };
        if !(spec.weight.is_finite()
            && (0.0..=crate::constraint::MAX_WEIGHT).contains(&spec.weight))
        {
            return Err(bad(format!(
                "weight must be a number in 0..={:e}, not {:e}",
                crate::constraint::MAX_WEIGHT,
                spec.weight
            )));
        }
        let spread = field.theta_spread().ok_or_else(|| {
            bad("is for decoders with training codes (a checkpoint); this model has none".into())
        })?;
        if spec.weight == 0.0 {
            return Ok(None);
        }
        let centre = match spec.centre {
            crate::spec::PriorCentre::Start => field.theta0(),
            crate::spec::PriorCentre::Mean => spread.mean.clone(),
        };
        let w = spec.weight.sqrt();
        Ok(Some(Prior {
            centre,
            scale: spread.std.iter().map(|s| w / s).collect(),
        }))
    }

    fn residual(&self, k: usize, theta: &[f64]) -> f64 {
        self.scale[k] * (theta[k] - self.centre[k])
    }

    /// `E` and `∂E/∂θ` with the prior's `Σ r_k²` added.
    fn add_to(&self, theta: &[f64], ev: &mut Evaluation) {
        for k in 0..theta.len() {
            let r = self.residual(k, theta);
            ev.energy += r * r;
            if let Some(g) = ev.grad_theta.get_mut(k) {
                *g += 2.0 * r * self.scale[k];
            }
        }
    }

    /// The residuals with the prior's rows appended (owned by no constraint).
    fn append(&self, theta: &[f64], dim: usize, r: &mut Residuals, jacobian: bool) {
        let n = theta.len();
        for k in 0..n {
            r.values.push(self.residual(k, theta));
            r.owner.push(usize::MAX);
            if jacobian {
                let mut row = vec![0.0; n];
                row[k] = self.scale[k];
                r.d_theta.extend(row);
                r.d_x.extend(std::iter::repeat_n(0.0, dim));
            }
        }
    }
}

/// [`frozen_mask`], refused when it leaves nothing free: with every parameter
/// frozen no constraint can move the shape (a floating point alone only slides
/// along it), so such an edit could only report what it started from.
fn movable_mask(names: &[String], freeze: &[String]) -> Result<Vec<bool>, DragError> {
    let frozen = frozen_mask(names, freeze)?;
    if frozen.iter().all(|f| *f) {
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
    Ok(frozen)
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
    fn new(every: usize) -> Trace {
        Trace {
            every,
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

/// Runs the solver on a resolved problem: a [`Solver`] stepped until it is done
/// (or the caller cancels), then its result.
pub fn solve_constraints<F: EditField>(
    field: &F,
    problem: Problem,
    options: SolveOptions<'_>,
) -> Result<EditResult, DragError> {
    let mut quiet = |_: usize, _: usize, _: f64| {};
    let progress = options.progress.unwrap_or(&mut quiet);
    let mut solver = Solver::new(field, problem, options.method)?;
    loop {
        if options.cancel.is_some_and(|c| c.load(Ordering::Relaxed)) {
            solver.cancel();
            break;
        }
        let status = solver.step()?;
        progress(status.iteration, status.planned, status.energy);
        if status.done {
            break;
        }
    }
    Ok(solver.finish())
}

/// Where a [`Solver`] is after one iteration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Status {
    /// Iterations run so far (all steps).
    pub iteration: usize,
    /// Iterations the solve may take at most (steps × iterations per step).
    pub planned: usize,
    /// The energy at the iteration's start.
    pub energy: f64,
    /// The increment of the drag (1-based) and how many there are.
    pub step: usize,
    pub steps: usize,
    /// True when the last increment has stopped: more `step` calls do nothing until a
    /// [`Solver::retarget`].
    pub done: bool,
}

/// The optimiser's own state within one increment.
enum State {
    Adam {
        theta: Adam,
        x: Adam,
    },
    /// The damping λ, and the residuals with their Jacobian at the current unknowns
    /// (kept while steps are rejected, dropped when one is taken).
    /// `origin`: θ where the increment began (the trust region's centre).
    Lm {
        lambda: f64,
        at: Option<Residuals>,
        origin: Vec<f64>,
    },
}

/// LM's damping at the start of each increment, and its bounds (docs/method.md; as the
/// reference: λ / 3 after a step that lowers E, × 4 after one that does not).
const LM_LAMBDA0: f64 = 1e-3;
const LM_LAMBDA_MIN: f64 = 1e-9;
/// Above this λ the step is a vanishing gradient step: no direction lowers E.
const LM_LAMBDA_MAX: f64 = 1e10;
/// LM stops an increment that is not the last at this energy: later increments
/// start from there, and the last one is solved to `stop_energy`.
const LM_INTERMEDIATE_ENERGY: f64 = 1e-8;
/// LM's defaults for the stopping rules of the last increment (|r| ≈ 1e-7).
const LM_STOP_ENERGY: f64 = 1e-14;
const LM_STOP_TOLERANCE: f64 = 1e-10;

/// A solve that a front end steers: [`new`](Solver::new) resolves nothing (the
/// problem is resolved), checks the settings and evaluates the start;
/// [`step`](Solver::step) runs one iteration; [`retarget`](Solver::retarget) moves
/// the drag targets (a live drag in the studio) and solves on from the current θ;
/// [`finish`](Solver::finish) gives the result with its report. [`solve`] is this
/// loop on top.
///
/// A drag is solved in increments (docs/method.md, "Solvers"; the paper's Fig. 8): each moves the targets a
/// fraction of the way from where the last left them, and is solved from the last
/// one's θ. Adam: `steps` increments of `iterations` each, as the paper's solver.
/// LM: with `continuation: auto`, as many as keep every increment's target move
/// within `continuation_length`; each stops on its energy, a step too small to
/// matter, or a damping too large to lower E.
pub struct Solver<'a> {
    engine: Box<dyn EnergyPath + 'a>,
    describe: String,
    dim: usize,
    names: Vec<String>,
    bounds: Option<Vec<(f64, f64)>>,
    /// The field's domain ([`Field::domain`]): retargets stay within it.
    domain: Option<f64>,
    /// The θ the field knows ([`Field::theta_spread`]), for the report's note.
    spread: Option<idrag_field::CodeSpread>,
    /// The latent prior's residuals, when the edit asks for it.
    prior: Option<Prior>,
    frozen: Vec<bool>,
    freeze: Vec<String>,
    theta0: Vec<f64>,
    constraints: Vec<Constraint>,
    notes: Vec<String>,
    spec: SolverSpec,
    baseline: bool,
    theta: Vec<f64>,
    /// The evaluation points: each drag's current increment target, pins' points,
    /// floating points where they are.
    xs: Vec<Vec<f64>>,
    /// The current run of increments: from where, and how many.
    from: Vec<Vec<f64>>,
    step: usize,
    steps: usize,
    /// Increments run before the current run (earlier retargets).
    steps_before: usize,
    state: State,
    it_in_step: usize,
    iterations: usize,
    history: Vec<f64>,
    trace: Trace,
    best: (f64, usize, Vec<f64>, Vec<Vec<f64>>),
    step_start: f64,
    stop_reason: StopReason,
    done: bool,
    before: Evaluation,
    started: Instant,
}

impl<'a> Solver<'a> {
    /// A solver for a resolved problem on `field`, at θ₀.
    pub fn new<F: EditField>(
        field: &'a F,
        problem: Problem,
        method: Method,
    ) -> Result<Solver<'a>, DragError> {
        let Problem {
            constraints,
            notes,
            solver: spec,
            freeze,
            latent_prior,
        } = problem;
        let baseline = method == Method::Baseline;
        // The baseline is the level-set energy alone: no prior either.
        let prior = Prior::of(field, latent_prior.as_ref())?.filter(|_| !baseline);
        spec.validate()?;
        let mut engine = field.energy_path(&constraints, &spec, baseline)?;
        let names = field.theta_names();
        let frozen = movable_mask(&names, &freeze)?;
        let theta0 = field.theta0();
        let mut before = engine.evaluate(At {
            constraints: &constraints,
            theta: &theta0,
            xs: &targets(&constraints, 1, 1),
            baseline,
            full: true,
        });
        if let Some(p) = &prior {
            p.add_to(&theta0, &mut before);
        }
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
        let from: Vec<Vec<f64>> = constraints.iter().map(|c| c.source.clone()).collect();
        let xs = from.clone();
        let mut solver = Solver {
            engine,
            describe: field.describe(),
            dim: field.dim(),
            names,
            bounds: field.theta_bounds(),
            domain: field.domain(),
            spread: field.theta_spread().cloned(),
            prior,
            frozen,
            freeze,
            theta: theta0.clone(),
            theta0,
            constraints,
            notes,
            spec,
            baseline,
            xs,
            from,
            step: 0,
            steps: 0,
            steps_before: 0,
            state: State::Lm {
                lambda: LM_LAMBDA0,
                at: None,
                origin: Vec::new(),
            },
            it_in_step: 0,
            iterations: 0,
            history: Vec::new(),
            trace: Trace::new(10),
            best: (f64::INFINITY, 0, Vec::new(), Vec::new()),
            step_start: f64::INFINITY,
            stop_reason: StopReason::Iterations,
            done: false,
            before,
            started: Instant::now(),
        };
        solver.plan();
        Ok(solver)
    }

    /// A solver for an edit file on `field`: its constraints resolved at θ₀.
    pub fn from_spec<F: EditField>(
        field: &'a F,
        spec: &EditSpec,
        method: Method,
    ) -> Result<Solver<'a>, DragError> {
        Solver::new(field, Problem::resolve(field, spec)?, method)
    }

    /// θ now.
    pub fn theta(&self) -> &[f64] {
        &self.theta
    }

    /// The constraints, with their current targets.
    pub fn constraints(&self) -> &[Constraint] {
        &self.constraints
    }

    /// Plans the increments from the current evaluation points to the targets and
    /// starts the first.
    fn plan(&mut self) {
        self.from = self.xs.clone();
        let longest = self
            .constraints
            .iter()
            .zip(&self.from)
            .filter(|(c, _)| c.kind == Kind::Drag)
            .map(|(c, x)| distance(&c.target, x))
            .fold(0.0, f64::max);
        self.steps_before += self.step;
        self.steps = self.spec.steps_for(longest);
        self.step = 0;
        self.done = false;
        self.next_step();
    }

    /// Starts the next increment: its targets, a fresh optimiser state.
    fn next_step(&mut self) {
        self.step += 1;
        let t = self.step as f64 / self.steps as f64;
        for (i, c) in self.constraints.iter().enumerate() {
            if c.kind != Kind::Floating {
                self.xs[i] = self.from[i]
                    .iter()
                    .zip(&c.target)
                    .map(|(p, q)| p + (q - p) * t)
                    .collect();
            }
        }
        self.state = match self.spec.method {
            Optimizer::Adam => State::Adam {
                theta: Adam::new(self.theta.len()),
                x: Adam::new(self.xs.len() * self.dim),
            },
            Optimizer::Lm => State::Lm {
                lambda: LM_LAMBDA0,
                at: None,
                origin: self.theta.clone(),
            },
        };
        self.history.clear();
        self.trace = Trace::new(match self.spec.method {
            Optimizer::Adam => 10,
            Optimizer::Lm => 1,
        });
        self.best.0 = f64::INFINITY;
        self.stop_reason = StopReason::Iterations;
        self.it_in_step = 0;
    }

    /// New targets for the drags (one per constraint, in order; pins and floating
    /// points keep theirs and their entries must be their current targets). The
    /// solve goes on from the current θ, in increments planned from where the
    /// drags are now.
    pub fn retarget(&mut self, targets: &[Vec<f64>]) -> Result<(), DragError> {
        if targets.len() != self.constraints.len() {
            return Err(DragError::Constraint {
                at: "targets".into(),
                message: format!(
                    "has {} points for {} constraints",
                    targets.len(),
                    self.constraints.len()
                ),
            });
        }
        for (i, (c, t)) in self.constraints.iter().zip(targets).enumerate() {
            let at = format!("targets[{i}]");
            if t.len() != self.dim || t.iter().any(|v| !v.is_finite()) {
                return Err(DragError::Constraint {
                    at,
                    message: format!("must be {} finite numbers", self.dim),
                });
            }
            if c.kind != Kind::Drag && *t != c.target {
                return Err(DragError::Constraint {
                    at,
                    message: "is not a drag: its target cannot move".into(),
                });
            }
            if let Some(half) = self.domain {
                crate::constraint::check_in_domain(t, half, &at)?;
            }
        }
        for (c, t) in self.constraints.iter_mut().zip(targets) {
            c.target = t.clone();
        }
        self.plan();
        Ok(())
    }

    /// Stops where it is: the result has [`StopReason::Cancelled`].
    pub fn cancel(&mut self) {
        self.stop_reason = StopReason::Cancelled;
        self.done = true;
    }

    /// The energy at the current θ and points.
    fn evaluate(&mut self, full: bool) -> Evaluation {
        let mut ev = self.engine.evaluate(At {
            constraints: &self.constraints,
            theta: &self.theta,
            xs: &self.xs,
            baseline: self.baseline,
            full,
        });
        if let Some(p) = &self.prior {
            p.add_to(&self.theta, &mut ev);
        }
        ev
    }

    /// The residuals at `theta` and `xs` (with their Jacobian when asked), the
    /// prior's rows after the constraints'.
    fn residuals(&mut self, theta: &[f64], xs: &[Vec<f64>], jacobian: bool) -> Residuals {
        let mut r = self.engine.residuals(
            At {
                constraints: &self.constraints,
                theta,
                xs,
                baseline: self.baseline,
                full: false,
            },
            jacobian,
        );
        if let Some(p) = &self.prior {
            p.append(theta, self.dim, &mut r, jacobian);
        }
        r
    }

    /// One iteration of the current increment; the next increment starts when this
    /// one stops.
    pub fn step(&mut self) -> Result<Status, DragError> {
        if self.done {
            return Ok(self.status(self.history.last().copied().unwrap_or(f64::NAN)));
        }
        let energy = match self.spec.method {
            Optimizer::Adam => self.adam_iteration()?,
            Optimizer::Lm => self.lm_iteration()?,
        };
        self.iterations += 1;
        self.it_in_step += 1;
        let stopped =
            self.stop_reason != StopReason::Iterations || self.it_in_step >= self.spec.iterations();
        // Continuation plans its increments after the settings were checked: the whole
        // solve still stops at the iteration limit.
        let exhausted = self.iterations >= idrag_limits::ITERATIONS.max as usize;
        if stopped || exhausted {
            if self.step < self.steps && !exhausted {
                self.next_step();
            } else {
                self.done = true;
            }
        }
        Ok(self.status(energy))
    }

    fn status(&self, energy: f64) -> Status {
        Status {
            iteration: self.iterations,
            planned: (self.steps_before + self.steps) * self.spec.iterations(),
            energy,
            step: self.steps_before + self.step,
            steps: self.steps_before + self.steps,
            done: self.done,
        }
    }

    /// Book-keeping of an iteration's starting energy: the trace, the step's start,
    /// the best iterate; the relative and absolute stopping rules.
    fn record(
        &mut self,
        energy: f64,
        stop_energy: Option<f64>,
        stop_tolerance: Option<f64>,
    ) -> Result<(), DragError> {
        if !energy.is_finite() {
            return Err(DragError::NonFinite {
                iteration: self.iterations,
                advice: match self.state {
                    State::Adam { .. } => {
                        "lower the solver's learning_rate, or keep the points away from sharp edges and symmetry axes"
                    }
                    State::Lm { .. } => {
                        "keep the points away from sharp edges and symmetry axes, or shorten each increment (a smaller solver.continuation_length)"
                    }
                },
            });
        }
        let it = self.it_in_step;
        self.history.push(energy);
        self.trace.record(it, energy);
        if it == 0 {
            self.step_start = energy;
        }
        if energy < self.best.0 {
            self.best = (energy, it, self.theta.clone(), self.xs.clone());
        }
        if stop_energy.is_some_and(|e| energy <= e) {
            self.stop_reason = StopReason::EnergyThreshold;
        } else if let Some(tol) = stop_tolerance {
            let w = match self.spec.method {
                Optimizer::Adam => self.spec.stop_window.max(1),
                Optimizer::Lm => 1,
            };
            let h = &self.history;
            if h.len() > w {
                let old = h[h.len() - 1 - w];
                if (old - energy).abs() <= tol * old.abs().max(1e-12) {
                    self.stop_reason = StopReason::Converged;
                }
            }
        }
        Ok(())
    }

    /// Frozen parameters back at θ₀, the others inside their ranges.
    fn keep_in_bounds(&mut self) {
        if let Some(b) = &self.bounds {
            for (t, (lo, hi)) in self.theta.iter_mut().zip(b) {
                *t = t.clamp(*lo, *hi);
            }
        }
        for (t, (f, t0)) in self
            .theta
            .iter_mut()
            .zip(self.frozen.iter().zip(&self.theta0))
        {
            if *f {
                *t = *t0;
            }
        }
    }

    fn adam_iteration(&mut self) -> Result<f64, DragError> {
        let ev = self.evaluate(false);
        let s = self.spec.clone();
        self.record(ev.energy, s.stop_energy, s.stop_tolerance)?;
        if self.stop_reason != StopReason::Iterations {
            return Ok(ev.energy);
        }
        let mut g = ev.grad_theta.clone();
        for (gi, f) in g.iter_mut().zip(&self.frozen) {
            if *f {
                *gi = 0.0;
            }
        }
        let previous = s.stop_step.map(|_| self.theta.clone());
        let State::Adam { theta: at, x: ax } = &mut self.state else {
            unreachable!("Adam's state in an Adam solve")
        };
        at.step(&mut self.theta, &g, s.learning_rate);
        let mut flat: Vec<f64> = self.xs.iter().flatten().copied().collect();
        let gx: Vec<f64> = ev.grad_x.iter().flatten().copied().collect();
        ax.step(&mut flat, &gx, s.learning_rate);
        self.keep_in_bounds();
        if let (Some(tol), Some(prev)) = (s.stop_step, &previous)
            && largest_step(prev, &self.theta, self.bounds.as_deref()) <= tol
        {
            self.stop_reason = StopReason::SmallStep;
            return Ok(ev.energy);
        }
        let d = self.dim;
        for (i, c) in self.constraints.iter().enumerate() {
            if c.kind == Kind::Floating {
                self.xs[i] = flat[i * d..(i + 1) * d].to_vec();
            }
        }
        Ok(ev.energy)
    }

    /// One Levenberg–Marquardt trial (`lm.rs`): the damped step on the free unknowns
    /// (θ entries neither frozen nor pressed against a bound, each scaled by its
    /// range; the floating points), taken when it lowers `E`.
    fn lm_iteration(&mut self) -> Result<f64, DragError> {
        let State::Lm { at, .. } = &mut self.state else {
            unreachable!("LM's state in an LM solve")
        };
        let r = match at.take() {
            Some(r) => r,
            None => {
                let (theta, xs) = (self.theta.clone(), self.xs.clone());
                self.residuals(&theta, &xs, true)
            }
        };
        let energy = r.energy();
        let last = self.step == self.steps;
        let s = &self.spec;
        let stop_energy = if last {
            s.stop_energy.unwrap_or(LM_STOP_ENERGY)
        } else {
            s.stop_energy.unwrap_or(0.0).max(LM_INTERMEDIATE_ENERGY)
        };
        let tolerance = s.stop_tolerance.unwrap_or(LM_STOP_TOLERANCE);
        // The relative test compares taken steps only (a rejected trial repeats E).
        self.record(energy, Some(stop_energy), None)?;
        if self.stop_reason != StopReason::Iterations {
            return Ok(energy);
        }
        // The unknowns: free θ entries (scaled by their range), then floating points.
        let (d, nt, m) = (self.dim, self.theta.len(), r.values.len());
        let gradient =
            |k: usize| -> f64 { (0..m).map(|p| r.d_theta[p * nt + k] * r.values[p]).sum() };
        let mut columns: Vec<(usize, f64)> = Vec::new();
        let latent_units = match (&self.spread, self.spec.latent_scale) {
            (Some(s), crate::spec::LatentScale::Spread) => Some(&s.std),
            _ => None,
        };
        for k in 0..nt {
            if self.frozen[k] {
                continue;
            }
            let mut scale = latent_units.map_or(1.0, |std| std[k]);
            if let Some(b) = &self.bounds {
                let (lo, hi) = b[k];
                scale = (hi - lo).max(1e-12);
                let g = gradient(k);
                // Pressed against a bound by the descent direction −g: held there.
                if (self.theta[k] <= lo && g > 0.0) || (self.theta[k] >= hi && g < 0.0) {
                    continue;
                }
            }
            columns.push((k, scale));
        }
        let floating: Vec<usize> = (0..self.constraints.len())
            .filter(|&i| self.constraints[i].kind == Kind::Floating)
            .collect();
        let n = columns.len() + floating.len() * d;
        let mut j = vec![0.0; m * n];
        for p in 0..m {
            for (c, &(k, scale)) in columns.iter().enumerate() {
                j[p * n + c] = r.d_theta[p * nt + k] * scale;
            }
            for (f, &i) in floating.iter().enumerate() {
                if r.owner[p] == i {
                    for e in 0..d {
                        j[p * n + columns.len() + f * d + e] = r.d_x[p * d + e];
                    }
                }
            }
        }
        let State::Lm { lambda, origin, .. } = &self.state else {
            unreachable!("LM's state in an LM solve")
        };
        let du = (n > 0)
            .then(|| crate::lm::damped_step(&j, m, n, &r.values, *lambda))
            .flatten();
        let Some(du) = du else {
            self.stop_reason = StopReason::Converged;
            return Ok(energy);
        };
        let mut theta = self.theta.clone();
        for (c, &(k, scale)) in columns.iter().enumerate() {
            theta[k] += du[c] * scale;
        }
        // The trust region: θ stays within `trust_radius` (in the step's units) of
        // where the increment began; a trial beyond it is drawn back onto it.
        if let Some(radius) = self.spec.trust_radius {
            let reach = columns
                .iter()
                .map(|&(k, scale)| ((theta[k] - origin[k]) / scale).powi(2))
                .sum::<f64>()
                .sqrt();
            if reach > radius {
                for &(k, _) in &columns {
                    theta[k] = origin[k] + (theta[k] - origin[k]) * radius / reach;
                }
            }
        }
        let mut xs = self.xs.clone();
        for (f, &i) in floating.iter().enumerate() {
            for e in 0..d {
                xs[i][e] += du[columns.len() + f * d + e];
            }
        }
        if let Some(b) = &self.bounds {
            for (t, (lo, hi)) in theta.iter_mut().zip(b) {
                *t = t.clamp(*lo, *hi);
            }
        }
        let trial = self.residuals(&theta, &xs, false);
        let State::Lm { lambda, at, .. } = &mut self.state else {
            unreachable!("LM's state in an LM solve")
        };
        let lowered = trial.energy();
        if lowered < energy {
            *lambda = (*lambda / 3.0).max(LM_LAMBDA_MIN);
            if energy - lowered <= tolerance * energy {
                self.stop_reason = StopReason::Converged;
            }
            let moved = largest_step(&self.theta, &theta, self.bounds.as_deref()).max(
                xs.iter()
                    .zip(&self.xs)
                    .map(|(a, b)| distance(a, b))
                    .fold(0.0, f64::max),
            );
            (self.theta, self.xs) = (theta, xs);
            if self.spec.stop_step.is_some_and(|tol| moved <= tol) {
                self.stop_reason = StopReason::SmallStep;
            }
        } else {
            *lambda *= 4.0;
            if *lambda > LM_LAMBDA_MAX {
                self.stop_reason = StopReason::Converged;
            }
            *at = Some(r);
        }
        Ok(energy)
    }

    /// The result: θ, the floating points, and the report (evaluated at the end with
    /// every term; Adam's best iterate of the last increment when the iterations
    /// ended above where it began).
    pub fn finish(mut self) -> EditResult {
        let mut after = self.evaluate(true);
        if after.energy > self.step_start && self.best.0 < after.energy && !self.best.2.is_empty() {
            self.notes.push(format!(
                "the iterations ended at E = {:.3e}, above the step's start ({:.3e}); kept the best iterate (iteration {}, E = {:.3e}); a smaller learning_rate may do better",
                after.energy, self.step_start, self.best.1, self.best.0
            ));
            self.theta = std::mem::take(&mut self.best.2);
            self.xs = std::mem::take(&mut self.best.3);
            after = self.evaluate(true);
        }
        let (before, xs) = (&self.before, &self.xs);
        let reports: Vec<ConstraintReport> = self
            .constraints
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let w = crate::energy::weights(c, self.baseline);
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
                        distance(&xs[i], &c.source)
                    } else {
                        after.values[i].abs()
                    },
                    final_position: floating.then(|| xs[i].clone()),
                    curvature_target: c.curvature_target(),
                    curvature_before: before.curvatures[i].clone(),
                    curvature_after: after.curvatures[i].clone(),
                }
            })
            .collect();
        let in_the_way = bounds_in_the_way(
            &self.names,
            self.bounds.as_deref(),
            &self.frozen,
            &self.theta,
            &reports,
        );
        self.notes.extend(in_the_way);
        self.notes.extend(constraints_off(&reports));
        if let Some(s) = &self.spread {
            let d = s.distance(&self.theta);
            if d > FAR_FROM_TRAINING * s.farthest.max(1.0) {
                self.notes.push(format!(
                    "the latent code ends {d:.1} spreads from the training codes' mean (the farthest training code is {:.1}): a shape the decoder never learned, which may look nothing like its training shapes; a shorter drag, or pins on what should stay, keep it closer",
                    s.farthest
                ));
            }
        }
        let report = Report {
            field: self.describe,
            baseline: self.baseline,
            method: self.spec.method.name(),
            parameter_names: self.names,
            theta0: self.theta0,
            theta: self.theta.clone(),
            frozen: self.freeze,
            energy_before: before.energy,
            energy_after: after.energy,
            iterations: self.iterations,
            steps: self.steps_before + self.steps,
            stop_reason: self.stop_reason,
            stop_tolerance: self.spec.stop_tolerance,
            path: self.engine.name(),
            precision: self.engine.precision(),
            seconds: self.started.elapsed().as_secs_f64(),
            notes: self.notes,
            constraints: reports,
            energy_trace: self.trace.values,
            energy_trace_every: self.trace.every,
        };
        EditResult {
            theta: self.theta,
            constraints: self.constraints,
            floating: self.xs,
            report,
        }
    }
}

fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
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
