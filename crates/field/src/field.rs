//! The [`Field`] abstraction: `f(θ, x)` for a batch of points, written with burn
//! backend ops so that the same code runs on plain tensors and on any depth of
//! stacked `Autodiff` backends (docs/method.md, "Derivatives").

use crate::tensor::{TensorBatch, constant};
use burn_backend::{Backend, Shape, tensor::FloatTensor};
use idrag_model::{PlainMlp, SineNet};
use idrag_shape::Model;

/// A parametric field `f(θ, x)`: negative inside, the shape is `f = 0` (docs/method.md, "Fields").
///
/// θ is a flat vector; [`theta_split`](Field::theta_split) says how it is cut into
/// tensors for [`eval`](Field::eval) (procedural: one `[1]` per parameter; neural:
/// one `[latent]`).
pub trait Field: Sync {
    /// 2 or 3.
    fn dim(&self) -> usize;
    /// The parameters the field was loaded with, θ₀.
    fn theta0(&self) -> Vec<f64>;
    /// One name per entry of θ.
    fn theta_names(&self) -> Vec<String>;
    /// Ranges of θ's entries, if bounded (procedural parameters).
    fn theta_bounds(&self) -> Option<Vec<(f64, f64)>> {
        None
    }
    /// Lengths of the tensors θ is given as.
    fn theta_split(&self) -> Vec<usize>;
    /// `f` at `N` points: `xs` holds `dim` coordinate tensors of shape `[N]`,
    /// `theta` the tensors of [`theta_split`](Field::theta_split). Returns `[N]`.
    fn eval<B: Backend>(&self, theta: &[FloatTensor<B>], xs: &[FloatTensor<B>]) -> FloatTensor<B>;
    /// `f(θ, x)` at one point in plain `f64` (no graph), for meshing and checks.
    fn value(&self, theta: &[f64], x: &[f64]) -> f64;
    /// What the field is, for reports.
    fn describe(&self) -> String;
    /// The fast path (docs/method.md, "Derivatives"), where the field has one: `f`, `∇ₓf`, `∇ₓ²f` by
    /// forward-mode jets on the backend it is given (no stacking needed).
    fn fast_jet<B: Backend>(
        &self,
        _theta: &[FloatTensor<B>],
        _xs: &[FloatTensor<B>],
    ) -> Option<crate::reference::Jet<B>> {
        None
    }
    /// Whether [`fast_jet`](Field::fast_jet) returns something.
    fn has_fast_path(&self) -> bool {
        false
    }
    /// The half-width `a` of the box `[-a, a]^dim` the field is defined on (a
    /// decoder: where it was trained); `None`: everywhere.
    fn domain(&self) -> Option<f64> {
        None
    }
    /// Where the θ the field knows lie (a decoder: its training codes), for noting
    /// an edit that leaves them; `None` when the field has no such set.
    fn theta_spread(&self) -> Option<&CodeSpread> {
        None
    }
}

/// The spread of a decoder's training codes: their mean μ and per-entry standard
/// deviation σ (DeepSDF's Gaussian prior on codes is centred there), and how far the
/// farthest of them lies, as [`distance`](CodeSpread::distance) measures.
#[derive(Clone, Debug, PartialEq)]
pub struct CodeSpread {
    pub mean: Vec<f64>,
    pub std: Vec<f64>,
    /// The codes' covariance `Σ` (row-major `[d, d]`, over the codes: `1/n`), scaled
    /// to a mean diagonal of 1: the shape of their cloud, whose correlations say
    /// which directions the training shapes vary in together (the codes metric of
    /// an edit's step, docs/method.md).
    pub covariance: Vec<f64>,
    /// The codes' mean variance, the scale [`covariance`](Self::covariance) was
    /// divided by.
    pub mean_variance: f64,
    /// The largest distance of a training code.
    pub farthest: f64,
}

impl CodeSpread {
    /// The spread of `codes` (rows of one length); `None` for fewer than two codes.
    pub fn of(codes: &[Vec<f64>]) -> Option<CodeSpread> {
        let n = codes.len();
        let d = codes.first()?.len();
        if n < 2 || d == 0 {
            return None;
        }
        let mean: Vec<f64> = (0..d)
            .map(|k| codes.iter().map(|c| c[k]).sum::<f64>() / n as f64)
            .collect();
        let var = |k: usize| codes.iter().map(|c| (c[k] - mean[k]).powi(2)).sum::<f64>() / n as f64;
        // A floor: an entry the codes barely use must not make every step in it "far".
        let scale = (0..d).map(var).sum::<f64>().sqrt() / (d as f64).sqrt();
        let std = (0..d)
            .map(|k| var(k).sqrt().max(0.1 * scale).max(1e-6))
            .collect();
        let mut covariance: Vec<f64> = (0..d * d)
            .map(|at| {
                let (k, l) = (at / d, at % d);
                codes
                    .iter()
                    .map(|c| (c[k] - mean[k]) * (c[l] - mean[l]))
                    .sum::<f64>()
                    / n as f64
            })
            .collect();
        let mean_variance = (0..d).map(|k| covariance[k * d + k]).sum::<f64>() / d as f64;
        if mean_variance > 0.0 {
            covariance.iter_mut().for_each(|c| *c /= mean_variance);
        }
        let mut s = CodeSpread {
            mean,
            std,
            covariance,
            mean_variance,
            farthest: 0.0,
        };
        s.farthest = codes.iter().map(|c| s.distance(c)).fold(0.0, f64::max);
        Some(s)
    }

    /// `‖(z − μ) / σ‖ / √d`: about 1 for a typical training code.
    pub fn distance(&self, z: &[f64]) -> f64 {
        let sum: f64 = z
            .iter()
            .zip(self.mean.iter().zip(&self.std))
            .map(|(z, (m, s))| ((z - m) / s).powi(2))
            .sum();
        (sum / self.mean.len() as f64).sqrt()
    }
}

/// A procedural model with its named, bounded parameters.
#[derive(Clone, Debug)]
pub struct ProceduralField {
    pub model: Model,
    pub theta: Vec<f64>,
}

impl ProceduralField {
    pub fn new(model: Model, theta: Vec<f64>) -> ProceduralField {
        ProceduralField { model, theta }
    }
}

impl Field for ProceduralField {
    fn dim(&self) -> usize {
        self.model.dim as usize
    }
    fn theta0(&self) -> Vec<f64> {
        self.theta.clone()
    }
    fn theta_names(&self) -> Vec<String> {
        self.model.params.iter().map(|p| p.name.clone()).collect()
    }
    fn theta_bounds(&self) -> Option<Vec<(f64, f64)>> {
        Some(self.model.params.iter().map(|p| (p.min, p.max)).collect())
    }
    fn theta_split(&self) -> Vec<usize> {
        vec![1; self.model.params.len()]
    }
    fn eval<B: Backend>(&self, theta: &[FloatTensor<B>], xs: &[FloatTensor<B>]) -> FloatTensor<B> {
        let th: Vec<TensorBatch<B>> = theta.iter().cloned().map(TensorBatch).collect();
        // 2D trees ignore z; give them a zero coordinate of the right shape.
        let z = match xs.get(2) {
            Some(z) => z.clone(),
            None => B::float_mul_scalar(xs[0].clone(), burn_backend::Scalar::Float(0.0)),
        };
        let x = [
            TensorBatch(xs[0].clone()),
            TensorBatch(xs[1].clone()),
            TensorBatch(z),
        ];
        self.model.eval(&th, &x).0
    }
    fn value(&self, theta: &[f64], x: &[f64]) -> f64 {
        let p = [x[0], x[1], x.get(2).copied().unwrap_or(0.0)];
        self.model.eval_f64(theta, &p)
    }
    fn describe(&self) -> String {
        format!(
            "procedural model `{}` ({}D, {} parameters)",
            self.model.name,
            self.model.dim,
            self.model.params.len()
        )
    }
}

/// A trained SIREN decoder with a latent code as θ.
#[derive(Clone, Debug)]
pub struct NeuralField {
    pub mlp: PlainMlp,
    pub code: Vec<f64>,
    /// The training codes' spread, when the decoder came with them (a checkpoint).
    pub spread: Option<CodeSpread>,
    /// The effective layers in [`SineNet`]'s layout (`W` as `[fan_in, fan_out]` rows,
    /// burn's), which the tensor paths read.
    net: SineNet<f64>,
}

impl NeuralField {
    /// The number of points `N`, the code as a `[1, latent]` row, the points as an
    /// `[N, dim]` matrix and a column of ones (`[z, x]` per point is `ones · z` beside
    /// `x`, so the code is never copied per point).
    pub(crate) fn inputs<B: Backend>(
        &self,
        theta: &[FloatTensor<B>],
        xs: &[FloatTensor<B>],
    ) -> (usize, FloatTensor<B>, FloatTensor<B>, FloatTensor<B>) {
        use burn_backend::TensorMetadata;
        let n = xs[0].shape().dims::<1>()[0];
        let z = B::float_reshape(theta[0].clone(), Shape::new([1, self.mlp.latent]));
        let cols: Vec<FloatTensor<B>> = xs
            .iter()
            .map(|c| B::float_reshape(c.clone(), Shape::new([n, 1])))
            .collect();
        let ones = constant::<B>(&vec![1.0; n], [n, 1], &xs[0]);
        (n, z, B::float_cat(cols, 1), ones)
    }
    pub(crate) fn net(&self) -> &SineNet<f64> {
        &self.net
    }

    pub fn new(mlp: PlainMlp, code: Vec<f64>) -> NeuralField {
        NeuralField {
            net: SineNet::from_plain(&mlp),
            mlp,
            code,
            spread: None,
        }
    }
}

impl Field for NeuralField {
    fn dim(&self) -> usize {
        self.mlp.dim
    }
    fn theta0(&self) -> Vec<f64> {
        self.code.clone()
    }
    fn theta_names(&self) -> Vec<String> {
        (0..self.mlp.latent).map(|i| format!("z{i}")).collect()
    }
    fn theta_split(&self) -> Vec<usize> {
        vec![self.mlp.latent]
    }
    /// `[z, x]` through the layers; the first layer as `z W_z + x W_x + b`, so the
    /// code is never copied per point.
    fn eval<B: Backend>(&self, theta: &[FloatTensor<B>], xs: &[FloatTensor<B>]) -> FloatTensor<B> {
        let (n, z, x, ones) = self.inputs::<B>(theta, xs);
        let (lat, dim) = (self.mlp.latent, self.mlp.dim);
        let u = || B::float_cat(vec![B::float_matmul(ones.clone(), z.clone()), x.clone()], 1);
        let mut h = x.clone();
        for (i, l) in self.net.layers.iter().enumerate() {
            let (wt, fan_in, fan_out) = (&l.w, &l.fan_in, &l.fan_out);
            let b = constant::<B>(&l.b, [1, *fan_out], &xs[0]);
            let a = if i == 0 {
                let wz = constant::<B>(&wt[..lat * fan_out], [lat, *fan_out], &xs[0]);
                let wx = constant::<B>(&wt[lat * fan_out..], [dim, *fan_out], &xs[0]);
                B::float_add(
                    B::float_add(
                        B::float_matmul(x.clone(), wx),
                        B::float_matmul(z.clone(), wz),
                    ),
                    b,
                )
            } else {
                if self.mlp.latent_in == Some(i) {
                    h = B::float_cat(vec![h, u()], 1);
                }
                let w = constant::<B>(wt, [*fan_in, *fan_out], &xs[0]);
                B::float_add(B::float_matmul(h, w), b)
            };
            h = if l.sine { B::float_sin(a) } else { a };
        }
        B::float_reshape(h, Shape::new([n]))
    }
    fn value(&self, theta: &[f64], x: &[f64]) -> f64 {
        let mut u = theta.to_vec();
        u.extend_from_slice(&x[..self.mlp.dim]);
        self.mlp.eval(&u)
    }
    fn fast_jet<B: Backend>(
        &self,
        theta: &[FloatTensor<B>],
        xs: &[FloatTensor<B>],
    ) -> Option<crate::reference::Jet<B>> {
        Some(self.jet(theta, xs))
    }
    fn has_fast_path(&self) -> bool {
        true
    }
    /// A decoder learned its shapes in `[-1, 1]^dim` (the datasets' samples).
    fn domain(&self) -> Option<f64> {
        Some(1.0)
    }
    fn theta_spread(&self) -> Option<&CodeSpread> {
        self.spread.as_ref()
    }
    fn describe(&self) -> String {
        let l = &self.mlp.layers;
        format!(
            "SIREN decoder {}D, {} × {}, latent {}",
            self.mlp.dim,
            l.len() - 1,
            l[0].fan_out,
            self.mlp.latent
        )
    }
}

#[cfg(test)]
mod tests {
    use super::CodeSpread;

    /// The spread of codes whose mean and deviations are known by hand.
    #[test]
    fn a_code_spread_measures_in_units_of_the_training_deviation() {
        // Entry 0: ±1 about 2 (σ = 1); entry 1: ±3 about 0 (σ = 3).
        let codes = vec![
            vec![1.0, -3.0],
            vec![3.0, 3.0],
            vec![1.0, 3.0],
            vec![3.0, -3.0],
        ];
        let s = CodeSpread::of(&codes).unwrap();
        assert_eq!(s.mean, vec![2.0, 0.0]);
        assert_eq!(s.std, vec![1.0, 3.0]);
        assert!((s.farthest - 1.0).abs() < 1e-12, "{}", s.farthest);
        assert_eq!(s.distance(&[2.0, 0.0]), 0.0);
        // Four deviations along entry 0, none along entry 1: √(16 / 2).
        assert!((s.distance(&[6.0, 0.0]) - 8f64.sqrt()).abs() < 1e-12);
        assert!(CodeSpread::of(&codes[..1]).is_none());
        // An entry the codes do not use gets a floor, not a zero deviation.
        let flat = CodeSpread::of(&[vec![0.0, 1.0], vec![0.0, -1.0]]).unwrap();
        assert!(flat.std[0] > 0.0 && flat.distance(&[0.1, 0.0]).is_finite());
    }
}
