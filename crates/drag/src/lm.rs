//! Levenberg–Marquardt on `E(u) = |r(u)|²` (docs/method.md, "Solvers"): the
//! unknowns of a step, their Jacobian, the damping rules, and the damped
//! Gauss–Newton step:
//!
//! `du = −Jᵀ (J Jᵀ + λ I)⁻¹ r = −(Jᵀ J + λ I)⁻¹ Jᵀ r`.
//!
//! Both forms are the same step (the push-through identity); the first is the
//! minimum-norm form when there are fewer residuals than unknowns (a drag on a
//! 32-d latent: a handful of residuals), the second the usual one otherwise, so the
//! smaller of the two systems is solved. As λ → 0 the first moves the unknowns only
//! along directions that change the residuals, which is why a latent does not drift
//! where no constraint holds it; large λ turns the step into a short gradient step.
//!
//! The systems are at most a few hundred unknowns or residuals and symmetric
//! positive definite (λ > 0): a dense Cholesky factorisation
//! ([`idrag_model::dense::cholesky_solve`]) is all they need.

use crate::DragError;
use crate::constraint::Kind;
use crate::energy::Residuals;
use crate::report::StopReason;
use crate::solver::{Optimiser, SolverCore, distance, largest_step};
use crate::spec::{CODES_RIDGE, SURFACE_RADIUS, StepMetric};
use idrag_model::dense::{cholesky, cholesky_solve, solve_lower, solve_lower_transposed};

/// The damping at the start of each increment, and its bounds (as the reference:
/// λ / 3 after a step that lowers E, × 4 after one that does not).
const LAMBDA0: f64 = 1e-3;
const LAMBDA_MIN: f64 = 1e-9;
/// Above this λ the step is a vanishing gradient step: no direction lowers E.
const LAMBDA_MAX: f64 = 1e10;
/// An increment that is not the last stops at this energy: later increments start
/// from there, and the last one is solved to `stop_energy`.
const INTERMEDIATE_ENERGY: f64 = 1e-8;
/// The defaults for the stopping rules of the last increment (|r| ≈ 1e-7).
const STOP_ENERGY: f64 = 1e-14;
const STOP_TOLERANCE: f64 = 1e-10;

/// Levenberg–Marquardt within one increment.
pub(crate) struct LmSolver {
    lambda: f64,
    /// The residuals with their Jacobian at the current unknowns, kept while trials
    /// are rejected and dropped when one is taken.
    at: Option<Residuals>,
    /// θ where the increment began: the trust region's centre.
    origin: Vec<f64>,
    /// The increment's step metric `G` over θ (row-major `[p, p]`), when it is a
    /// blend or the surface's (`Some(None)`: the latent or the codes metric
    /// alone), made at the increment's first iteration.
    metric: Option<Option<Vec<f64>>>,
    /// The step's factor `L` in that metric and the free columns it was made for.
    factors: Option<Factor>,
}

/// A metric's factor `L` (`None`: each column by its own unit) and the free
/// columns it was made for.
type Factor = (Vec<(usize, f64)>, Option<Vec<f64>>);

impl LmSolver {
    pub(crate) fn new(core: &SolverCore<'_>) -> LmSolver {
        LmSolver {
            lambda: LAMBDA0,
            at: None,
            origin: core.theta.clone(),
            metric: None,
            factors: None,
        }
    }
}

/// The increment's `G = (w_l I + w_c Ĝ_codes + w_s Ĝ_surface) / (w_l + w_c + w_s)`,
/// each `Ĝ` scaled to a mean diagonal of 1 (the JAX reference's blend), with `10⁻⁶ I`
/// so that a direction no vertex sees still costs something; `None` when the
/// metric is the latent or the codes one alone (those are factored directly), or
/// the field is not a decoder.
fn blended_metric(core: &mut SolverCore<'_>) -> Option<Vec<f64>> {
    let m = core.spec.step_metric();
    let spread = core.spread.as_ref()?;
    if m.surface == 0.0 && (m.latent == 0.0 || m.codes == 0.0) {
        return None;
    }
    let p = core.theta.len();
    let total = m.latent + m.codes + m.surface;
    let mut g = vec![0.0; p * p];
    let mut add = |weight: f64, part: &[f64]| {
        let trace: f64 = (0..p).map(|a| part[a * p + a]).sum();
        if weight > 0.0 && trace > 0.0 {
            let scale = weight / total / (trace / p as f64);
            g.iter_mut().zip(part).for_each(|(x, y)| *x += scale * y);
        }
    };
    add(m.latent, &identity(p));
    if m.codes > 0.0 {
        let all: Vec<usize> = (0..p).collect();
        add(
            m.codes,
            &inverse_of_factored(&covariance_factor(spread, &all)?, p),
        );
    }
    if m.surface > 0.0 {
        let handles: Vec<Vec<f64>> = (core.constraints.iter().zip(&core.xs))
            .filter(|(c, _)| c.kind == Kind::Drag)
            .map(|(_, x)| x.clone())
            .collect();
        let theta = core.theta.clone();
        let surface = core
            .surface
            .as_mut()?
            .metric(&theta, &handles, SURFACE_RADIUS);
        add(m.surface, &surface);
    }
    for a in 0..p {
        g[a * p + a] += 1e-6;
    }
    Some(g)
}

fn identity(p: usize) -> Vec<f64> {
    (0..p * p)
        .map(|at| if at / p == at % p { 1.0 } else { 0.0 })
        .collect()
}

/// `A⁻¹` for `A = L Lᵀ`, `L` lower triangular (row-major `[n, n]`).
fn inverse_of_factored(l: &[f64], n: usize) -> Vec<f64> {
    let mut inv = vec![0.0; n * n];
    for c in 0..n {
        let unit = (0..n).map(|a| if a == c { 1.0 } else { 0.0 }).collect();
        let x = solve_lower_transposed(l, n, solve_lower(l, n, unit));
        for (a, v) in x.into_iter().enumerate() {
            inv[a * n + c] = v;
        }
    }
    inv
}

/// The lower Cholesky factor of `a` (row-major `[n, n]`, symmetric positive
/// definite), zero above the diagonal.
fn lower_factor(mut a: Vec<f64>, n: usize) -> Option<Vec<f64>> {
    cholesky(&mut a, n)?;
    for x in 0..n {
        for y in x + 1..n {
            a[x * n + y] = 0.0;
        }
    }
    Some(a)
}

/// `L` with `L Lᵀ = (G_ff)⁻¹` on the free columns of the blended metric `g`: the
/// step `Δθ_f = L v` has `|v|² = Δθ_fᵀ G_ff Δθ_f`.
fn blend_factor(g: &[f64], p: usize, columns: &[(usize, f64)]) -> Option<Vec<f64>> {
    if columns.iter().any(|&(_, unit)| unit != 1.0) {
        return None;
    }
    let c = columns.len();
    let sub: Vec<f64> = (0..c * c)
        .map(|at| g[columns[at / c].0 * p + columns[at % c].0])
        .collect();
    let inverse = inverse_of_factored(&lower_factor(sub, c)?, c);
    lower_factor(inverse, c)
}

/// The unknowns of a step: the free θ entries (neither frozen nor pressed against a
/// bound by the descent direction), each with its unit, then the floating points.
///
/// With the codes metric ([`StepMetric::CODES`]) the free latent entries move
/// together: `Δθ_free = L v` with `L Lᵀ = Σ_ff + ρI` (the codes' covariance on the
/// free entries), so that the damped least-norm step in `v` is the least change of
/// `θ` in `|Δθ|²_G`, `G = (Σ_ff + ρI)⁻¹`: `|v|² = Δθᵀ G Δθ`.
struct Unknowns {
    /// `(k, unit)`: θ_k moves by `unit` per unit of the step.
    columns: Vec<(usize, f64)>,
    /// `L` (row-major `[c, c]` over `columns`, lower triangular): θ's columns
    /// move by `L v`; `None`: each by its own unit.
    mix: Option<Vec<f64>>,
    /// The floating constraints, `dim` unknowns each.
    floating: Vec<usize>,
    dim: usize,
}

impl Unknowns {
    /// The unknowns at `r`; `factors` keeps the metric's factor `L` of the last
    /// free columns (on a decoder's latent they stay the same within an increment,
    /// so `L` is made once, not at every iteration).
    fn of(
        core: &SolverCore<'_>,
        r: &Residuals,
        metric: Option<&[f64]>,
        factors: &mut Option<Factor>,
    ) -> Unknowns {
        let (nt, m) = (core.theta.len(), r.values.len());
        let gradient =
            |k: usize| -> f64 { (0..m).map(|p| r.d_theta[p * nt + k] * r.values[p]).sum() };
        let latent_units = match (&core.spread, core.spec.latent_scale) {
            (Some(s), crate::spec::LatentScale::Spread) => Some(&s.std),
            _ => None,
        };
        let mut columns = Vec::new();
        for k in 0..nt {
            if core.frozen[k] {
                continue;
            }
            let mut unit = latent_units.map_or(1.0, |std| std[k]);
            if let Some(b) = &core.bounds {
                let (lo, hi) = b[k];
                unit = (hi - lo).max(1e-12);
                let g = gradient(k);
                if (core.theta[k] <= lo && g > 0.0) || (core.theta[k] >= hi && g < 0.0) {
                    continue;
                }
            }
            columns.push((k, unit));
        }
        let floating = (0..core.constraints.len())
            .filter(|&i| core.constraints[i].kind == Kind::Floating)
            .collect();
        let made = factors
            .as_ref()
            .filter(|(made_for, _)| *made_for == columns);
        let mix = match made {
            Some((_, mix)) => mix.clone(),
            None => {
                let mix = match (&core.spread, metric) {
                    (Some(_), Some(g)) => blend_factor(g, nt, &columns),
                    (Some(spread), None) if core.spec.step_metric() == StepMetric::CODES => {
                        codes_factor(spread, &columns)
                    }
                    _ => None,
                };
                *factors = Some((columns.clone(), mix.clone()));
                mix
            }
        };
        Unknowns {
            columns,
            mix,
            floating,
            dim: core.dim,
        }
    }

    /// θ's change for the step's first `columns.len()` entries `v`, per column.
    fn theta_step(&self, v: &[f64]) -> Vec<f64> {
        let c = self.columns.len();
        match &self.mix {
            None => (0..c).map(|a| v[a] * self.columns[a].1).collect(),
            Some(l) => (0..c)
                .map(|a| (0..=a).map(|b| l[a * c + b] * v[b]).sum())
                .collect(),
        }
    }

    /// The length of θ's change `dtheta` (per column) in the step's units: `|v|`
    /// for `Δθ = L v`.
    fn step_length(&self, dtheta: &[f64]) -> f64 {
        let c = self.columns.len();
        let v: Vec<f64> = match &self.mix {
            None => (0..c).map(|a| dtheta[a] / self.columns[a].1).collect(),
            Some(l) => solve_lower(l, c, dtheta.to_vec()),
        };
        v.iter().map(|x| x * x).sum::<f64>().sqrt()
    }

    fn len(&self) -> usize {
        self.columns.len() + self.floating.len() * self.dim
    }

    /// The Jacobian of the residuals in these unknowns, row-major `[m, len]`.
    fn jacobian(&self, r: &Residuals, nt: usize) -> Vec<f64> {
        let (m, n, d) = (r.values.len(), self.len(), self.dim);
        let cols = self.columns.len();
        let mut j = vec![0.0; m * n];
        for p in 0..m {
            match &self.mix {
                None => {
                    for (c, &(k, unit)) in self.columns.iter().enumerate() {
                        j[p * n + c] = r.d_theta[p * nt + k] * unit;
                    }
                }
                // ∂r/∂v = (∂r/∂θ) L.
                Some(l) => {
                    for b in 0..cols {
                        j[p * n + b] = (b..cols)
                            .map(|a| r.d_theta[p * nt + self.columns[a].0] * l[a * cols + b])
                            .sum();
                    }
                }
            }
            for (f, &i) in self.floating.iter().enumerate() {
                if r.owner[p] == i {
                    let at = p * n + self.columns.len() + f * d;
                    j[at..at + d].copy_from_slice(&r.d_x[p * d..(p + 1) * d]);
                }
            }
        }
        j
    }
}

impl Optimiser for LmSolver {
    fn trace_every(&self) -> usize {
        1
    }

    /// One trial: the damped step on the free unknowns, taken when it lowers `E`.
    fn iterate(&mut self, core: &mut SolverCore<'_>) -> Result<f64, DragError> {
        let r = match self.at.take() {
            Some(r) => r,
            None => {
                let (theta, xs) = (core.theta.clone(), core.xs.clone());
                core.residuals(&theta, &xs, true)
            }
        };
        let energy = r.energy();
        let s = &core.spec;
        let stop_energy = if core.step == core.steps {
            s.stop_energy.unwrap_or(STOP_ENERGY)
        } else {
            s.stop_energy.unwrap_or(0.0).max(INTERMEDIATE_ENERGY)
        };
        let tolerance = s.stop_tolerance.unwrap_or(STOP_TOLERANCE);
        // The relative test compares taken steps only (a rejected trial repeats E).
        core.record(
            energy,
            Some(stop_energy),
            None,
            "keep the points away from sharp edges and symmetry axes, or shorten each increment (a smaller solver.continuation_length)",
        )?;
        if core.stop_reason != StopReason::Iterations {
            return Ok(energy);
        }
        let metric = self.metric.get_or_insert_with(|| blended_metric(core));
        let unknowns = Unknowns::of(core, &r, metric.as_deref(), &mut self.factors);
        let (m, n) = (r.values.len(), unknowns.len());
        let du = (n > 0)
            .then(|| {
                damped_step(
                    &unknowns.jacobian(&r, core.theta.len()),
                    m,
                    n,
                    &r.values,
                    self.lambda,
                )
            })
            .flatten();
        let Some(du) = du else {
            core.stop_reason = StopReason::Converged;
            return Ok(energy);
        };
        let mut theta = core.theta.clone();
        for (&(k, _), step) in unknowns.columns.iter().zip(unknowns.theta_step(&du)) {
            theta[k] += step;
        }
        // The trust region: θ stays within `trust_radius` (in the step's units) of
        // where the increment began; a trial beyond it is drawn back onto it.
        if let Some(radius) = core.spec.trust_radius {
            let moved: Vec<f64> = (unknowns.columns.iter())
                .map(|&(k, _)| theta[k] - self.origin[k])
                .collect();
            let reach = unknowns.step_length(&moved);
            if reach > radius {
                for &(k, _) in &unknowns.columns {
                    theta[k] = self.origin[k] + (theta[k] - self.origin[k]) * radius / reach;
                }
            }
        }
        let mut xs = core.xs.clone();
        let d = core.dim;
        for (f, &i) in unknowns.floating.iter().enumerate() {
            let at = unknowns.columns.len() + f * d;
            for e in 0..d {
                xs[i][e] += du[at + e];
            }
        }
        core.clamp_to_bounds(&mut theta);
        let lowered = core.residuals(&theta, &xs, false).energy();
        if lowered < energy {
            self.lambda = (self.lambda / 3.0).max(LAMBDA_MIN);
            if energy - lowered <= tolerance * energy {
                core.stop_reason = StopReason::Converged;
            }
            let moved = largest_step(&core.theta, &theta, core.bounds.as_deref()).max(
                xs.iter()
                    .zip(&core.xs)
                    .map(|(a, b)| distance(a, b))
                    .fold(0.0, f64::max),
            );
            (core.theta, core.xs) = (theta, xs);
            if core.spec.stop_step.is_some_and(|tol| moved <= tol) {
                core.stop_reason = StopReason::SmallStep;
            }
        } else {
            self.lambda *= 4.0;
            if self.lambda > LAMBDA_MAX {
                core.stop_reason = StopReason::Converged;
            }
            self.at = Some(r);
        }
        Ok(energy)
    }
}

/// `L` with `L Lᵀ = Σ_ff + ρI`, `Σ` the training codes' covariance on the free
/// columns (row-major `[c, c]`); `None` when a column has a unit other than 1 (a
/// latent measured in its spread already) or the matrix is not positive definite.
fn codes_factor(spread: &idrag_field::CodeSpread, columns: &[(usize, f64)]) -> Option<Vec<f64>> {
    if columns.iter().any(|&(_, unit)| unit != 1.0) {
        return None;
    }
    let free: Vec<usize> = columns.iter().map(|&(k, _)| k).collect();
    covariance_factor(spread, &free)
}

/// `L` with `L Lᵀ = Σ_ff + ρI` on the latent entries `free` (row-major `[c, c]`,
/// zero above the diagonal), `Σ` the training codes' covariance at a mean variance
/// of 1: the codes metric's factor, for LM's step and the latent prior.
pub(crate) fn covariance_factor(
    spread: &idrag_field::CodeSpread,
    free: &[usize],
) -> Option<Vec<f64>> {
    let (c, d) = (free.len(), spread.mean.len());
    if c == 0 || free.iter().any(|&k| k >= d) {
        return None;
    }
    let a: Vec<f64> = (0..c * c)
        .map(|at| {
            let (x, y) = (free[at / c], free[at % c]);
            spread.covariance[x * d + y] + if x == y { CODES_RIDGE } else { 0.0 }
        })
        .collect();
    lower_factor(a, c)
}

/// `du` for the Jacobian `j` (row-major `[m, n]`), the residuals `r` (`m`) and the
/// damping `lambda`; `None` when the system is not numerically positive definite.
pub(crate) fn damped_step(
    j: &[f64],
    m: usize,
    n: usize,
    r: &[f64],
    lambda: f64,
) -> Option<Vec<f64>> {
    debug_assert_eq!(j.len(), m * n);
    if m <= n {
        // (J Jᵀ + λ I) y = r, du = −Jᵀ y.
        let mut a = damped_gram(m, lambda, |p, q| {
            (0..n).map(|k| j[p * n + k] * j[q * n + k]).sum()
        });
        let y = cholesky_solve(&mut a, m, r.to_vec())?;
        Some(
            (0..n)
                .map(|k| -(0..m).map(|p| j[p * n + k] * y[p]).sum::<f64>())
                .collect(),
        )
    } else {
        // (Jᵀ J + λ I) du = −Jᵀ r.
        let mut a = damped_gram(n, lambda, |p, q| {
            (0..m).map(|k| j[k * n + p] * j[k * n + q]).sum()
        });
        let g: Vec<f64> = (0..n)
            .map(|p| -(0..m).map(|k| j[k * n + p] * r[k]).sum::<f64>())
            .collect();
        cholesky_solve(&mut a, n, g)
    }
}

/// The symmetric `[size, size]` matrix of `entry(p, q)` (computed for `q ≤ p`) with
/// `λ` added on the diagonal.
fn damped_gram(size: usize, lambda: f64, entry: impl Fn(usize, usize) -> f64) -> Vec<f64> {
    let mut a = vec![0.0; size * size];
    for p in 0..size {
        for q in 0..=p {
            let s = entry(p, q);
            a[p * size + q] = s;
            a[q * size + p] = s;
        }
        a[p * size + p] += lambda;
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Both forms against the normal equations solved on a tiny problem by hand.
    #[test]
    fn both_forms_give_the_damped_step() {
        // J = [[1, 2, 0], [0, 1, 1]], r = [1, -1], λ = 0.5.
        let j = [1.0, 2.0, 0.0, 0.0, 1.0, 1.0];
        let r = [1.0, -1.0];
        let du = damped_step(&j, 2, 3, &r, 0.5).unwrap();
        // (JᵀJ + λI) du = −Jᵀ r must hold.
        let jtj = |p: usize, q: usize| (0..2).map(|k| j[k * 3 + p] * j[k * 3 + q]).sum::<f64>();
        for p in 0..3 {
            let lhs: f64 = (0..3).map(|q| jtj(p, q) * du[q]).sum::<f64>() + 0.5 * du[p];
            let rhs = -(0..2).map(|k| j[k * 3 + p] * r[k]).sum::<f64>();
            assert!((lhs - rhs).abs() < 1e-12, "{p}: {lhs} vs {rhs}");
        }
        // The transposed problem (3 residuals, 2 unknowns) takes the other form.
        let jt = [1.0, 0.0, 2.0, 1.0, 0.0, 1.0];
        let r3 = [1.0, 0.5, -2.0];
        let du = damped_step(&jt, 3, 2, &r3, 1e-3).unwrap();
        for p in 0..2 {
            let jtj: Vec<f64> = (0..2)
                .map(|q| (0..3).map(|k| jt[k * 2 + p] * jt[k * 2 + q]).sum())
                .collect();
            let lhs: f64 = jtj[0] * du[0] + jtj[1] * du[1] + 1e-3 * du[p];
            let rhs = -(0..3).map(|k| jt[k * 2 + p] * r3[k]).sum::<f64>();
            assert!((lhs - rhs).abs() < 1e-12);
        }
    }

    #[test]
    fn an_indefinite_system_is_refused() {
        let j = [f64::NAN, 1.0];
        assert!(damped_step(&j, 1, 2, &[1.0], 1e-3).is_none());
    }
}
