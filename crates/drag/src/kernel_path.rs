//! The edit energy on the hand-written kernel ([`idrag_field::kernel`]): the
//! decoder's jets `(f, ∇f, ∇²f)` at the constraint points come from the kernel's
//! forward pass, each constraint's energy and its gradient in its jet from the same
//! `terms` formulas on dual numbers (`energy::dual_energy`), and `∂E/∂z`, `∂E/∂x`
//! from the kernel's reverse pass. Same numbers as [`crate::evaluate`]; tested against it.

use crate::constraint::{Constraint, Kind};
use crate::energy::{Evaluation, dual_energy, weights};
use crate::path::{At, EnergyPath};
use idrag_field::dual::Dual;

/// Duals over one point's jet `(f, ∇f, pairs)`: at most 10 variables.
type D = Dual;
use idrag_field::kernel::{
    KernelFloat, Order, PointJet, SirenKernel, Workspace, pair_index, pairs,
};
use idrag_model::PlainMlp;

/// A kernel with buffers for one edit's constraints.
pub struct KernelPath<F> {
    kernel: SirenKernel<F>,
    /// Every point to second order, for the report's curvatures.
    full: Workspace<F>,
    /// Only the orders the weights need, for the iterations.
    lean: Workspace<F>,
}

/// The order of derivatives a constraint's weighted terms need.
fn order(c: &Constraint, baseline: bool) -> Order {
    let w = weights(c, baseline);
    if w[3] != 0.0 {
        Order::Hessian
    } else if w[1] != 0.0 || w[2] != 0.0 {
        Order::Gradient
    } else {
        Order::Value
    }
}

impl<F: KernelFloat> KernelPath<F> {
    pub fn new(mlp: &PlainMlp, constraints: &[Constraint], baseline: bool) -> KernelPath<F> {
        let kernel = SirenKernel::<F>::new(mlp);
        let full = kernel.workspace(&vec![Order::Hessian; constraints.len()]);
        let orders: Vec<Order> = constraints.iter().map(|c| order(c, baseline)).collect();
        let lean = kernel.workspace(&orders);
        KernelPath { kernel, full, lean }
    }
}

impl<F: KernelFloat> EnergyPath for KernelPath<F> {
    fn name(&self) -> &'static str {
        "kernel"
    }
    fn precision(&self) -> &'static str {
        if std::mem::size_of::<F>() == 4 {
            "f32"
        } else {
            "f64"
        }
    }
    /// `E` and its gradients at θ = z and the points `xs`. With `full == false`
    /// only the energy and the gradients are meaningful (terms whose weight is zero
    /// are not computed to the order they would need).
    fn evaluate(&mut self, at: At<'_>) -> Evaluation {
        let At {
            constraints,
            theta,
            xs,
            baseline,
            full,
        } = at;
        let ws = if full { &mut self.full } else { &mut self.lean };
        let jets = self.kernel.forward(ws, theta, xs);
        let d = self.kernel.dim();
        let pr = pairs(d);
        let mut energy = 0.0;
        let mut adjoints = Vec::with_capacity(constraints.len());
        let mut term_values = Vec::with_capacity(constraints.len());
        let mut curvatures = Vec::with_capacity(constraints.len());
        for (c, j) in constraints.iter().zip(&jets) {
            let f = D::variable(j.value, 0);
            let g: Vec<D> = (0..d).map(|k| D::variable(j.grad[k], 1 + k)).collect();
            let p: Vec<D> = (0..pr.len())
                .map(|q| D::variable(j.pairs[q], 1 + d + q))
                .collect();
            let h: Vec<D> = (0..d * d).map(|k| p[pair_index(d, k / d, k % d)]).collect();
            let (total, terms, k) = dual_energy(c, baseline, &f, &g, &h);
            energy += total.v;
            adjoints.push(PointJet {
                value: total.d[0],
                grad: total.d[1..1 + d].to_vec(),
                pairs: total.d[1 + d..1 + d + pr.len()].to_vec(),
            });
            term_values.push(terms);
            curvatures.push(k);
        }
        let (grad_theta, gx) = self.kernel.backward(ws, &adjoints);
        Evaluation {
            energy,
            terms: term_values,
            values: jets.iter().map(|j| j.value).collect(),
            gradients: jets.iter().map(|j| j.grad.clone()).collect(),
            hessians: jets
                .iter()
                .map(|j| {
                    (0..d * d)
                        .map(|k| j.pairs[pair_index(d, k / d, k % d)])
                        .collect()
                })
                .collect(),
            curvatures,
            grad_theta,
            grad_x: constraints
                .iter()
                .zip(gx)
                .map(|(c, g)| match c.kind {
                    Kind::Floating => g,
                    _ => vec![0.0; d],
                })
                .collect(),
        }
    }
}
