//! The latent prior (docs/method.md, "Energies"): residuals `√w (θ_k − c_k) / σ_k`
//! that keep a decoder's code near the training codes (their mean, or where the edit
//! started), in units of the codes' spread, added to the energy after the
//! constraints' terms.

use crate::DragError;
use crate::energy::{Evaluation, Residuals};
use idrag_field::Field;

/// The latent prior's residuals `√w (θ_k − c_k) / σ_k`, one per θ entry.
pub(crate) struct Prior {
    centre: Vec<f64>,
    /// `√w / σ_k`.
    scale: Vec<f64>,
}

impl Prior {
    pub(crate) fn of<F: Field>(
        field: &F,
        spec: Option<&crate::spec::LatentPriorSpec>,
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
        Ok(Some(Prior {
            centre,
            scale: spread.std.iter().map(|s| w / s).collect(),
        }))
    }

    fn residual(&self, k: usize, theta: &[f64]) -> f64 {
        self.scale[k] * (theta[k] - self.centre[k])
    }

    /// `E` and `∂E/∂θ` with the prior's `Σ r_k²` added.
    pub(crate) fn add_to(&self, theta: &[f64], ev: &mut Evaluation) {
        for k in 0..theta.len() {
            let r = self.residual(k, theta);
            ev.energy += r * r;
            if let Some(g) = ev.grad_theta.get_mut(k) {
                *g += 2.0 * r * self.scale[k];
            }
        }
    }

    /// The residuals with the prior's rows appended (owned by no constraint).
    pub(crate) fn append(&self, theta: &[f64], dim: usize, r: &mut Residuals, jacobian: bool) {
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
