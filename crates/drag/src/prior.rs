//! The latent prior (docs/method.md, "Energies"): residuals `M (θ − c)` that keep a
//! decoder's code near the training codes (their mean, or where the edit started),
//! measured as LM's step is (in units of the codes' spread, or in their covariance
//! under `solver.metric: codes`), added to the energy after the constraints' terms.

use crate::DragError;
use crate::energy::{Evaluation, Residuals};
use idrag_field::Field;

/// The latent prior's residuals `r = M (θ − c)`, one per θ entry: `M` is
/// `diag(√w / σ_k)` in the latent metric, and `√w L⁻¹` in the codes metric
/// (`L Lᵀ = Σ + ρ v̄ I`, the codes' covariance in their own units, `v̄` their mean
/// variance), so that `|r|² = w (θ − c)ᵀ G (θ − c)` is measured as the step is.
pub(crate) struct Prior {
    centre: Vec<f64>,
    /// `M`, row-major `[n, n]`.
    matrix: Vec<f64>,
}

impl Prior {
    pub(crate) fn of<F: Field>(
        field: &F,
        spec: Option<&crate::spec::LatentPriorSpec>,
        metric: crate::spec::StepMetric,
    ) -> Result<Option<Prior>, DragError> {
        let Some(spec) = spec else {
            return Ok(None);
        };
        let bad = |message: String| DragError::LatentPrior { message };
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
        let n = centre.len();
        let mut matrix = vec![0.0; n * n];
        // A blend with a share of the codes metric measures the prior in it (the
        // surface's metric changes with every increment; a prior stays put).
        match metric.codes > 0.0 {
            false => {
                for k in 0..n {
                    matrix[k * n + k] = w / spread.std[k];
                }
            }
            true => {
                // In the codes' own units `L_a = √v̄ L`, so `M = √w L_a⁻¹ = (√w / √v̄) L⁻¹`,
                // column by column.
                let all: Vec<usize> = (0..n).collect();
                let l = crate::lm::covariance_factor(spread, &all).ok_or_else(|| {
                    bad("the training codes' covariance is not positive definite".into())
                })?;
                let scale = w / spread.mean_variance.sqrt();
                for c in 0..n {
                    let unit = (0..n).map(|a| if a == c { 1.0 } else { 0.0 }).collect();
                    let column = idrag_model::dense::solve_lower(&l, n, unit);
                    for (a, x) in column.into_iter().enumerate() {
                        matrix[a * n + c] = scale * x;
                    }
                }
            }
        }
        Ok(Some(Prior { centre, matrix }))
    }

    fn residuals(&self, theta: &[f64]) -> Vec<f64> {
        let n = theta.len();
        (0..n)
            .map(|k| {
                (0..n)
                    .map(|l| self.matrix[k * n + l] * (theta[l] - self.centre[l]))
                    .sum()
            })
            .collect()
    }

    /// `E` and `∂E/∂θ` with the prior's `Σ r_k²` added.
    pub(crate) fn add_to(&self, theta: &[f64], ev: &mut Evaluation) {
        let n = theta.len();
        for (k, r) in self.residuals(theta).into_iter().enumerate() {
            ev.energy += r * r;
            for l in 0..n {
                if let Some(g) = ev.grad_theta.get_mut(l) {
                    *g += 2.0 * r * self.matrix[k * n + l];
                }
            }
        }
    }

    /// The residuals with the prior's rows appended (owned by no constraint).
    pub(crate) fn append(&self, theta: &[f64], dim: usize, r: &mut Residuals, jacobian: bool) {
        let n = theta.len();
        for (k, v) in self.residuals(theta).into_iter().enumerate() {
            r.values.push(v);
            r.owner.push(usize::MAX);
            if jacobian {
                r.d_theta
                    .extend_from_slice(&self.matrix[k * n..(k + 1) * n]);
                r.d_x.extend(std::iter::repeat_n(0.0, dim));
            }
        }
    }
}
