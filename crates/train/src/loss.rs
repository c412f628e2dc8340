//! The training loss of a batch (docs/training.md, "The model"), in one place for
//! every engine:
//!
//! `L = mean_rows |clamp(f, ±δ) − clamp(s, ±δ)|  +  λ mean_shapes ‖z‖²  +  Lip(θ)`,
//!
//! with a straight-through clamp of the prediction ([`clamped_l1`]). The burn engine
//! ([`crate::batch_gradients`]) builds it from tensors; the fused step
//! ([`crate::FusedStep`]) takes the same terms row by row ([`clamped_l1_row`],
//! [`code_term`]). Both return a [`BatchGradients`].

use burn::optim::GradientsParams;
use burn::tensor::Tensor;

/// One batch: `samples` rows for each shape of `shapes`, in that order.
#[derive(Clone, Copy, Debug)]
pub struct Batch<'a> {
    pub shapes: &'a [usize],
    pub samples: usize,
    /// `[rows, dim]` row-major.
    pub points: &'a [f32],
    /// `[rows]`.
    pub sdf: &'a [f32],
}

/// The loss settings a batch's gradient needs.
#[derive(Clone, Copy, Debug)]
pub struct LossWeights {
    /// The clamp δ of the L1 term.
    pub clamp: f64,
    /// The code regulariser's λ.
    pub code_reg: f64,
}

impl LossWeights {
    /// A run's weights: its config's clamp and code regulariser.
    pub fn of(config: &crate::TrainConfig) -> LossWeights {
        LossWeights {
            clamp: config.clamp,
            code_reg: config.code_reg,
        }
    }
}

/// The loss of one step, term by term.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LossTerms {
    pub l1: f64,
    pub code_reg: f64,
    pub lipschitz: f64,
}

impl LossTerms {
    pub fn total(&self) -> f64 {
        self.l1 + self.code_reg + self.lipschitz
    }
}

/// A batch's loss terms and their gradients, as burn's optimisers take them.
pub struct BatchGradients {
    pub terms: LossTerms,
    /// The decoder's weights, biases and Lipschitz bounds.
    pub decoder: GradientsParams,
    /// The latent table.
    pub codes: GradientsParams,
}

/// `mean |clamp(f, ±δ) − clamp(s, ±δ)|`, with a straight-through clamp of the
/// prediction: the value is exactly the clamped loss, but a prediction beyond ±δ on
/// the wrong side of its target still gets a gradient. With a plain clamp such
/// predictions get none, and a 3D decoder that overshoots early (all outside) never
/// recovers (seen here on the tables: L1 stuck at 0.114).
pub fn clamped_l1(pred: Tensor<2>, sdf: Tensor<2>, delta: f64) -> Tensor<1> {
    let p = pred.clone().detach();
    // Beyond ±δ on the wrong side of the (clamped) target: let the gradient through.
    let above = p.clone().greater_elem(delta).float() * sdf.clone().lower_elem(delta).float();
    let below = p.lower_elem(-delta).float() * sdf.clone().greater_elem(-delta).float();
    let clamped =
        pred.clone().clamp(-delta, delta) + (pred.clone() - pred.detach()) * (above + below);
    (clamped - sdf.clamp(-delta, delta)).abs().mean()
}

/// One row of [`clamped_l1`]: `|clamp(f) − clamp(s)|` and `∂/∂f` of it (before the
/// mean's `1/rows`).
pub(crate) fn clamped_l1_row(f: f32, s: f32, delta: f32) -> (f32, f32) {
    let e = f.clamp(-delta, delta) - s.clamp(-delta, delta);
    let pass =
        (-delta..=delta).contains(&f) || (f > delta && s < delta) || (f < -delta && s > -delta);
    let sign = if e > 0.0 {
        1.0
    } else if e < 0.0 {
        -1.0
    } else {
        0.0
    };
    (e.abs(), if pass { sign } else { 0.0 })
}

/// The code term `λ mean_s ‖z_s‖²` over the batch's shapes, its gradient
/// `2λ z_s / |shapes|` added into `grad` (both `[shapes, latent]` tables).
pub(crate) fn code_term(
    codes: &[f32],
    shapes: &[usize],
    latent: usize,
    code_reg: f64,
    grad: &mut [f32],
) -> f64 {
    let mut sum = 0.0f64;
    let scale = 2.0 * code_reg / shapes.len() as f64;
    for &s in shapes {
        let z = &codes[s * latent..(s + 1) * latent];
        let gz = &mut grad[s * latent..(s + 1) * latent];
        for (g, &v) in gz.iter_mut().zip(z) {
            sum += (v as f64) * (v as f64);
            *g += (scale * v as f64) as f32;
        }
    }
    code_reg * sum / shapes.len() as f64
}

/// The value of a one-element tensor (NaN when it has none).
pub(crate) fn scalar(t: Tensor<1>) -> f64 {
    t.into_data()
        .convert::<f64>()
        .try_to_vec::<f64>()
        .ok()
        .and_then(|v| v.first().copied())
        .unwrap_or(f64::NAN)
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Device, TensorData};

    #[test]
    fn the_clamped_loss_has_its_value_and_a_gradient_on_the_wrong_side() {
        let device = Device::flex().autodiff();
        // f = 0.5 beyond δ, target −0.05: loss |0.1 − (−0.05)| = 0.15, and f must be pushed down.
        let f = Tensor::<2>::from_data(TensorData::new(vec![0.5f32, 0.3], [2, 1]), &device)
            .require_grad();
        let s = Tensor::<2>::from_data(TensorData::new(vec![-0.05f32, 0.4], [2, 1]), &device);
        let loss = clamped_l1(f.clone(), s, 0.1);
        let v = idrag_model::values(loss.clone())[0];
        assert!((v - 0.075).abs() < 1e-6, "{v}");
        let g = idrag_model::values(f.grad(&loss.backward()).unwrap());
        assert!(g[0] > 0.0, "{g:?}");
        assert_eq!(g[1], 0.0);
        // The row form agrees, value and gradient (burn's mean has the 1/rows).
        for (k, (f, s)) in [(0.5f32, -0.05f32), (0.3, 0.4)].into_iter().enumerate() {
            let (e, d) = clamped_l1_row(f, s, 0.1);
            assert!((e - [0.15, 0.0][k]).abs() < 1e-6, "{k}: {e}");
            assert_eq!(d / 2.0, g[k], "{k}");
        }
    }

    #[test]
    fn the_code_term_and_its_gradient_match_finite_differences() {
        let codes = [0.3f32, -0.2, 0.5, 0.1, -0.4, 0.25];
        let shapes = [2, 0];
        let value = |c: &[f32]| code_term(c, &shapes, 2, 0.7, &mut [0.0; 6]);
        let mut grad = [0.0f32; 6];
        let v = code_term(&codes, &shapes, 2, 0.7, &mut grad);
        assert!(
            (v - 0.7 * (0.09 + 0.04 + 0.16 + 0.0625) / 2.0).abs() < 1e-7,
            "{v}"
        );
        for k in 0..6 {
            let mut up = codes;
            up[k] += 1e-3;
            let fd = (value(&up) - v) / 1e-3;
            assert!(
                (fd - grad[k] as f64).abs() < 1e-3,
                "{k}: {fd} vs {}",
                grad[k]
            );
        }
    }
}
