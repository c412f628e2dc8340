//! The SIREN conformance suite (`idrag_model::conformance`) on this crate's
//! evaluators: the edit kernel in `f64` and `f32` (values, `∇ₓf`, `∇ₓ²f`, and `∂f/∂z`
//! by its reverse pass), the tensor jets of [`NeuralField::jet`] and the plain tensor
//! forward of [`NeuralField`]'s [`Field::eval`].

use crate::kernel::{KernelFloat, Order, PointJet, SirenKernel, Workspace, pairs};
use crate::tensor::TensorBatch;
use crate::{Field, NeuralField};
use burn_backend::FloatDType;
use burn_backend::tensor::FloatTensor;
use burn_flex::Flex;
use idrag_model::conformance::{SirenEvaluator, Subject};
use idrag_model::siren_conformance;

/// The edit kernel at Hessian order.
struct Kernel<F: KernelFloat> {
    kernel: SirenKernel<F>,
    code: Vec<f64>,
}

impl<F: KernelFloat> Kernel<F> {
    fn jets(&self, points: &[Vec<f64>]) -> (Workspace<F>, Vec<PointJet>) {
        let mut ws = self.kernel.workspace(&vec![Order::Hessian; points.len()]);
        let jets = self.kernel.forward(&mut ws, &self.code, points);
        (ws, jets)
    }
}

/// The `f64` kernel's tolerance; the `f32` one's is `f32` rounding.
trait Tolerance {
    const TOLERANCE: f64;
}
impl Tolerance for f64 {
    const TOLERANCE: f64 = 1e-10;
}
impl Tolerance for f32 {
    const TOLERANCE: f64 = 1e-5;
}

impl<F: KernelFloat + Tolerance> SirenEvaluator for Kernel<F> {
    const TOLERANCE: f64 = F::TOLERANCE;
    fn new(s: &Subject) -> Self {
        Kernel {
            kernel: SirenKernel::new(&s.mlp),
            code: s.code.clone(),
        }
    }
    fn values(&mut self, points: &[Vec<f64>]) -> Vec<f64> {
        self.jets(points).1.iter().map(|j| j.value).collect()
    }
    fn gradients(&mut self, points: &[Vec<f64>]) -> Option<Vec<Vec<f64>>> {
        Some(self.jets(points).1.into_iter().map(|j| j.grad).collect())
    }
    fn hessians(&mut self, points: &[Vec<f64>]) -> Option<Vec<Vec<f64>>> {
        let d = points[0].len();
        let pairs = pairs(d);
        let full = |j: PointJet| {
            let mut h = vec![0.0; d * d];
            for (&(c, e), v) in pairs.iter().zip(&j.pairs) {
                (h[c * d + e], h[e * d + c]) = (*v, *v);
            }
            h
        };
        Some(self.jets(points).1.into_iter().map(full).collect())
    }
    /// One reverse pass with the adjoint `∂E/∂f = 1` at every point, `∂/∂z` kept apart.
    fn code_jacobians(&mut self, points: &[Vec<f64>]) -> Option<Vec<Vec<f64>>> {
        let (mut ws, jets) = self.jets(points);
        let adjoint: Vec<PointJet> = jets
            .iter()
            .map(|j| PointJet {
                value: 1.0,
                grad: vec![0.0; j.grad.len()],
                pairs: vec![0.0; j.pairs.len()],
            })
            .collect();
        Some(self.kernel.backward_points(&mut ws, &adjoint).0)
    }
}

siren_conformance!(
    kernel_f64,
    Kernel<f64>,
    [values, gradients, hessians, code_jacobians]
);
siren_conformance!(
    kernel_f32,
    Kernel<f32>,
    [values, gradients, hessians, code_jacobians]
);

/// [`NeuralField`] on burn's flex backend in `f64`.
struct Tensors {
    field: NeuralField,
}

impl Tensors {
    fn inputs(&self, points: &[Vec<f64>]) -> (Vec<FloatTensor<Flex>>, Vec<FloatTensor<Flex>>) {
        let dev = Default::default();
        let batch = |v: &[f64]| TensorBatch::<Flex>::from_f64(v, &dev, FloatDType::F64).0;
        let theta = vec![batch(&self.field.theta0())];
        let columns = (0..self.field.dim())
            .map(|c| batch(&points.iter().map(|x| x[c]).collect::<Vec<_>>()))
            .collect();
        (theta, columns)
    }

    fn read(t: &FloatTensor<Flex>) -> Vec<f64> {
        TensorBatch::<Flex>(t.clone()).to_f64()
    }

    /// Per point, the entries of a jet's columns.
    fn per_point(columns: &[FloatTensor<Flex>], n: usize) -> Vec<Vec<f64>> {
        let columns: Vec<Vec<f64>> = columns.iter().map(Self::read).collect();
        (0..n)
            .map(|p| columns.iter().map(|c| c[p]).collect())
            .collect()
    }
}

impl SirenEvaluator for Tensors {
    const TOLERANCE: f64 = 1e-10;
    fn new(s: &Subject) -> Self {
        Tensors {
            field: NeuralField::new(s.mlp.clone(), s.code.clone()),
        }
    }
    /// The value-only forward ([`Field::eval`]).
    fn values(&mut self, points: &[Vec<f64>]) -> Vec<f64> {
        let (theta, xs) = self.inputs(points);
        Self::read(&self.field.eval::<Flex>(&theta, &xs))
    }
    fn gradients(&mut self, points: &[Vec<f64>]) -> Option<Vec<Vec<f64>>> {
        let (theta, xs) = self.inputs(points);
        let jet = self.field.jet::<Flex>(&theta, &xs);
        Some(Self::per_point(&jet.grad, points.len()))
    }
    fn hessians(&mut self, points: &[Vec<f64>]) -> Option<Vec<Vec<f64>>> {
        let (theta, xs) = self.inputs(points);
        let jet = self.field.jet::<Flex>(&theta, &xs);
        Some(Self::per_point(&jet.hess, points.len()))
    }
}

siren_conformance!(tensors, Tensors, [values, gradients, hessians]);

/// The tensor jets' own values (the jet carries `f` beside its derivatives).
struct TensorJets(Tensors);

impl SirenEvaluator for TensorJets {
    const TOLERANCE: f64 = 1e-10;
    fn new(s: &Subject) -> Self {
        TensorJets(Tensors::new(s))
    }
    fn values(&mut self, points: &[Vec<f64>]) -> Vec<f64> {
        let (theta, xs) = self.0.inputs(points);
        Tensors::read(&self.0.field.jet::<Flex>(&theta, &xs).value)
    }
}

siren_conformance!(tensor_jets, TensorJets, [values]);
