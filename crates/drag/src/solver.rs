//! The solver: Levenberg–Marquardt on the residuals or Adam on the energy, over θ
//! and the floating points from θ₀ (docs/method.md, "Energies"), with parameters kept in their ranges,
//! frozen parameters, stopping rules and drags solved in increments (continuation),
//! behind one steerable [`Solver`].

use crate::DragError;
use crate::adam::AdamSolver;
use crate::constraint::{Constraint, Kind, resolve};
use crate::energy::{Evaluation, Residuals, TermValues};
use crate::lm::LmSolver;
use crate::path::{At, EditField, EnergyPath};
use crate::prior::Prior;
pub use crate::report::{ConstraintReport, EditResult, Report, StopReason};
use crate::report::{
    FAR_FROM_TRAINING, bounds_in_the_way, constraints_off, floating_outside, offset_clamped,
};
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
    Prior::of(field, spec.latent_prior.as_ref(), spec.solver.step_metric())?;
    spec.solver.validate()
}

/// [`frozen_mask`], refused when it leaves nothing free: with every parameter
/// frozen no constraint can move the shape (a floating point alone only slides
/// along it), so such an edit could only report what it started from.
fn movable_mask(names: &[String], freeze: &[String]) -> Result<Vec<bool>, DragError> {
    let frozen = frozen_mask(names, freeze)?;
    if frozen.iter().all(|f| *f) {
        return Err(DragError::Freeze {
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
            .ok_or_else(|| DragError::Freeze {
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

/// An optimiser within one increment of a drag: a fresh one starts each increment
/// and is stepped on the [`SolverCore`] until the core's stop reason is set or the
/// increment's iterations are spent.
pub(crate) trait Optimiser {
    /// One iteration: records the energy at its start ([`SolverCore::record`]) and
    /// moves θ and the floating points; returns that energy.
    fn iterate(&mut self, core: &mut SolverCore<'_>) -> Result<f64, DragError>;
    /// How often the report's energy trace samples the iterations.
    fn trace_every(&self) -> usize;
}

/// A fresh optimiser of the kind the edit file asks for.
fn optimiser_for(core: &SolverCore<'_>) -> Box<dyn Optimiser> {
    match core.spec.method {
        Optimizer::Adam => Box::new(AdamSolver::new(core)),
        Optimizer::Lm => Box::new(LmSolver::new(core)),
    }
}

/// The lowest-energy iterate of the current increment.
struct Best {
    energy: f64,
    iteration: usize,
    theta: Vec<f64>,
    xs: Vec<Vec<f64>>,
}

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
    core: SolverCore<'a>,
    optimiser: Box<dyn Optimiser>,
}

/// Everything of a solve but the optimiser's own state: the problem, the unknowns
/// (θ and the evaluation points), the increments and the book-keeping the report
/// is made of.
pub(crate) struct SolverCore<'a> {
    engine: Box<dyn EnergyPath + 'a>,
    describe: String,
    pub(crate) dim: usize,
    names: Vec<String>,
    pub(crate) bounds: Option<Vec<(f64, f64)>>,
    /// The field's domain ([`Field::domain`]): retargets stay within it.
    domain: Option<f64>,
    /// The θ the field knows ([`Field::theta_spread`]), for the report's note and
    /// LM's latent units.
    pub(crate) spread: Option<idrag_field::CodeSpread>,
    /// The latent prior's residuals, when the edit asks for it.
    prior: Option<Prior>,
    /// The surface the `surface` step metric measures, when the metric has a share of it.
    pub(crate) surface: Option<crate::SurfaceMotion>,
    pub(crate) frozen: Vec<bool>,
    freeze: Vec<String>,
    theta0: Vec<f64>,
    pub(crate) constraints: Vec<Constraint>,
    notes: Vec<String>,
    pub(crate) spec: SolverSpec,
    baseline: bool,
    pub(crate) theta: Vec<f64>,
    /// The evaluation points: each drag's current increment target, pins' points,
    /// floating points where they are.
    pub(crate) xs: Vec<Vec<f64>>,
    /// The current run of increments: from where, and how many.
    from: Vec<Vec<f64>>,
    pub(crate) step: usize,
    pub(crate) steps: usize,
    /// Increments run before the current run (earlier retargets).
    steps_before: usize,
    it_in_step: usize,
    iterations: usize,
    history: Vec<f64>,
    trace: Trace,
    best: Option<Best>,
    step_start: f64,
    pub(crate) stop_reason: StopReason,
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
        let prior =
            Prior::of(field, latent_prior.as_ref(), spec.step_metric())?.filter(|_| !baseline);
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
                return Err(DragError::NotTwiceDifferentiable {
                    at: format!("constraints[{i}]"),
                    point: constraints[i].target.clone(),
                });
            }
        }
        let from: Vec<Vec<f64>> = constraints.iter().map(|c| c.source.clone()).collect();
        let xs = from.clone();
        let surface = match spec.step_metric().surface > 0.0 && spec.method == Optimizer::Lm {
            true => field.surface_motion(),
            false => None,
        };
        if surface.is_none() && spec.step_metric().surface > 0.0 && field.theta_spread().is_some() {
            let message = match field.dim() {
                3 => {
                    "the surface metric measures the motion of the decoder's surface, and this code has none in the domain"
                }
                _ => {
                    "the surface metric is for 3D decoders (it measures the motion of a surface mesh); a 2D decoder's step takes `latent` or `codes`"
                }
            };
            return Err(DragError::Solver {
                at: "solver.metric".into(),
                message: message.into(),
            });
        }
        let core = SolverCore {
            engine,
            describe: field.describe(),
            dim: field.dim(),
            names,
            bounds: field.theta_bounds(),
            domain: field.domain(),
            spread: field.theta_spread().cloned(),
            prior,
            surface,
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
            it_in_step: 0,
            iterations: 0,
            history: Vec::new(),
            trace: Trace::new(1),
            best: None,
            step_start: f64::INFINITY,
            stop_reason: StopReason::Iterations,
            done: false,
            before,
            started: Instant::now(),
        };
        let optimiser = optimiser_for(&core);
        let mut solver = Solver { core, optimiser };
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
        &self.core.theta
    }

    /// The constraints, with their current targets.
    pub fn constraints(&self) -> &[Constraint] {
        &self.core.constraints
    }

    /// Plans the increments from the current evaluation points to the targets and
    /// starts the first.
    fn plan(&mut self) {
        self.core.plan();
        self.next_step();
    }

    /// Starts the next increment: its targets, a fresh optimiser.
    fn next_step(&mut self) {
        self.core.next_step();
        self.optimiser = optimiser_for(&self.core);
        self.core.trace = Trace::new(self.optimiser.trace_every());
    }

    /// New targets for the drags (one per constraint, in order; pins and floating
    /// points keep theirs and their entries must be their current targets). The
    /// solve goes on from the current θ, in increments planned from where the
    /// drags are now.
    pub fn retarget(&mut self, targets: &[Vec<f64>]) -> Result<(), DragError> {
        let core = &mut self.core;
        if targets.len() != core.constraints.len() {
            return Err(DragError::Retarget {
                at: "targets".into(),
                message: format!(
                    "has {} points for {} constraints",
                    targets.len(),
                    core.constraints.len()
                ),
            });
        }
        for (i, (c, t)) in core.constraints.iter().zip(targets).enumerate() {
            let at = format!("targets[{i}]");
            if t.len() != core.dim || t.iter().any(|v| !v.is_finite()) {
                return Err(DragError::Retarget {
                    at,
                    message: format!("must be {} finite numbers", core.dim),
                });
            }
            if c.kind != Kind::Drag && *t != c.target {
                return Err(DragError::Retarget {
                    at,
                    message: "is not a drag: its target cannot move".into(),
                });
            }
            if let Some(half) = core.domain {
                crate::constraint::check_in_domain(t, half, &at)?;
            }
        }
        for (c, t) in core.constraints.iter_mut().zip(targets) {
            c.target = t.clone();
        }
        self.plan();
        Ok(())
    }

    /// Stops where it is: the result has [`StopReason::Cancelled`].
    pub fn cancel(&mut self) {
        self.core.stop_reason = StopReason::Cancelled;
        self.core.done = true;
    }

    /// One iteration of the current increment; the next increment starts when this
    /// one stops.
    pub fn step(&mut self) -> Result<Status, DragError> {
        let core = &mut self.core;
        if core.done {
            return Ok(core.status(core.history.last().copied().unwrap_or(f64::NAN)));
        }
        let energy = self.optimiser.iterate(core)?;
        core.iterations += 1;
        core.it_in_step += 1;
        let stopped =
            core.stop_reason != StopReason::Iterations || core.it_in_step >= core.spec.iterations();
        // Continuation plans its increments after the settings were checked: the whole
        // solve still stops at the iteration limit.
        let exhausted = core.iterations >= idrag_limits::ITERATIONS.max as usize;
        if stopped || exhausted {
            if core.step < core.steps && !exhausted {
                self.next_step();
            } else {
                core.done = true;
            }
        }
        Ok(self.core.status(energy))
    }

    /// The result: θ, the floating points, and the report (evaluated at the end with
    /// every term; Adam's best iterate of the last increment when the iterations
    /// ended above where it began).
    pub fn finish(self) -> EditResult {
        self.core.finish()
    }
}

impl SolverCore<'_> {
    /// Plans the increments from the current evaluation points to the targets.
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
    }

    /// The next increment's targets, and its book-keeping reset.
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
        self.history.clear();
        self.best = None;
        self.stop_reason = StopReason::Iterations;
        self.it_in_step = 0;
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

    /// The energy at the current θ and points.
    pub(crate) fn evaluate(&mut self, full: bool) -> Evaluation {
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
    pub(crate) fn residuals(
        &mut self,
        theta: &[f64],
        xs: &[Vec<f64>],
        jacobian: bool,
    ) -> Residuals {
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

    /// Book-keeping of an iteration's starting energy: the trace, the step's start,
    /// the best iterate; the relative and absolute stopping rules. `advice` is what
    /// to change when the energy is not finite, for the optimiser that ran.
    pub(crate) fn record(
        &mut self,
        energy: f64,
        stop_energy: Option<f64>,
        stop_tolerance: Option<f64>,
        advice: &'static str,
    ) -> Result<(), DragError> {
        if !energy.is_finite() {
            return Err(DragError::NonFinite {
                iteration: self.iterations,
                advice,
            });
        }
        let it = self.it_in_step;
        self.history.push(energy);
        self.trace.record(it, energy);
        if it == 0 {
            self.step_start = energy;
        }
        if self.best.as_ref().is_none_or(|b| energy < b.energy) {
            self.best = Some(Best {
                energy,
                iteration: it,
                theta: self.theta.clone(),
                xs: self.xs.clone(),
            });
        }
        if stop_energy.is_some_and(|e| energy <= e) {
            self.stop_reason = StopReason::EnergyThreshold;
        } else if let Some(tol) = stop_tolerance {
            let w = self.spec.stop_window.max(1);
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

    /// `theta` inside the parameters' ranges.
    pub(crate) fn clamp_to_bounds(&self, theta: &mut [f64]) {
        if let Some(b) = &self.bounds {
            for (t, (lo, hi)) in theta.iter_mut().zip(b) {
                *t = t.clamp(*lo, *hi);
            }
        }
    }

    /// Frozen parameters back at θ₀, the others inside their ranges.
    pub(crate) fn keep_in_bounds(&mut self) {
        let mut theta = std::mem::take(&mut self.theta);
        self.clamp_to_bounds(&mut theta);
        for (t, (f, t0)) in theta.iter_mut().zip(self.frozen.iter().zip(&self.theta0)) {
            if *f {
                *t = *t0;
            }
        }
        self.theta = theta;
    }

    fn finish(mut self) -> EditResult {
        let mut after = self.evaluate(true);
        if let Some(best) = self.best.take()
            && after.energy > self.step_start
            && best.energy < after.energy
        {
            self.notes.push(format!(
                "the iterations ended at E = {:.3e}, above the step's start ({:.3e}); kept the best iterate (iteration {}, E = {:.3e}); a smaller learning_rate may do better",
                after.energy, self.step_start, best.iteration, best.energy
            ));
            self.theta = best.theta;
            self.xs = best.xs;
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
        self.notes.extend(floating_outside(&reports, self.domain));
        self.notes.extend(offset_clamped(&self.constraints));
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
            metric: (self.spec.method == Optimizer::Lm && self.spread.is_some())
                .then(|| self.spec.step_metric().name()),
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

pub(crate) fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// The largest parameter change from `a` to `b`, each as a fraction of its range
/// (absolute without ranges).
pub(crate) fn largest_step(a: &[f64], b: &[f64], bounds: Option<&[(f64, f64)]>) -> f64 {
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
