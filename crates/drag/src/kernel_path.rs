//! The edit energy on the hand-written kernel ([`idrag_field::kernel`]): the
//! decoder's jets `(f, ∇f, ∇²f)` at the constraint points come from the kernel's
//! forward pass, each constraint's energy and its gradient in its jet from the same
//! `terms` formulas on dual numbers (`energy::dual_energy`), and `∂E/∂z`, `∂E/∂x`
//! from the kernel's reverse pass. Same numbers as [`crate::evaluate`]; tested against it.

use crate::constraint::{Constraint, Kind};
use crate::energy::{
    Evaluation, Residuals, dual_energy, dual_residuals, residual_count, residual_terms, targets_of,
    weights,
};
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
    /// Each point repeated once per residual, for the Jacobian, with the residual
    /// counts it was made for.
    jacobian: Option<(Vec<usize>, Workspace<F>)>,
    orders: Vec<Order>,
}

/// A point's jet `(f, ∇f, ∇²f)` as duals in its own `1 + d + d(d+1)/2` entries.
fn jet_duals(j: &PointJet, d: usize) -> (D, Vec<D>, Vec<D>) {
    let np = pairs(d).len();
    let f = D::variable(j.value, 0);
    let g: Vec<D> = (0..d).map(|k| D::variable(j.grad[k], 1 + k)).collect();
    let p: Vec<D> = (0..np)
        .map(|q| D::variable(j.pairs[q], 1 + d + q))
        .collect();
    let h: Vec<D> = (0..d * d).map(|k| p[pair_index(d, k / d, k % d)]).collect();
    (f, g, h)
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
        KernelPath {
            kernel,
            full,
            lean,
            jacobian: None,
            orders,
        }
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
            let (f, g, h) = jet_duals(j, d);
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

    /// The residuals from the lean forward pass; with `jacobian`, one forward and one
    /// backward pass over a workspace that holds each point once per residual, seeded
    /// with that residual's derivatives in the point's jet, so that the per-point
    /// `∂/∂z` of the backward pass are the rows of `∂r/∂z`.
    fn residuals(&mut self, at: At<'_>, jacobian: bool) -> Residuals {
        let At {
            constraints,
            theta,
            xs,
            baseline,
            ..
        } = at;
        let d = self.kernel.dim();
        let mut out = Residuals::default();
        if !jacobian {
            let jets = self.kernel.forward(&mut self.lean, theta, xs);
            for (i, (c, j)) in constraints.iter().zip(&jets).enumerate() {
                let h: Vec<f64> = (0..d * d)
                    .map(|k| j.pairs[pair_index(d, k / d, k % d)])
                    .collect();
                let r = residual_terms(
                    &j.value,
                    &j.grad,
                    &h,
                    &targets_of(c, &j.value),
                    weights(c, baseline),
                );
                out.owner.extend(std::iter::repeat_n(i, r.len()));
                out.values.extend(r);
            }
            return out;
        }
        let counts: Vec<usize> = constraints
            .iter()
            .map(|c| residual_count(c, baseline, d))
            .collect();
        if self.jacobian.as_ref().is_none_or(|(c, _)| *c != counts) {
            let orders: Vec<Order> = self
                .orders
                .iter()
                .zip(&counts)
                .flat_map(|(&o, &n)| std::iter::repeat_n(o, n))
                .collect();
            self.jacobian = Some((counts.clone(), self.kernel.workspace(&orders)));
        }
        // One forward pass on the points, copied once per residual.
        let jets = self.kernel.forward(&mut self.lean, theta, xs);
        let ws = &mut self.jacobian.as_mut().expect("made above").1;
        self.kernel.replicate(ws, &self.lean, &counts);
        let np = pairs(d).len();
        let mut adjoints = Vec::with_capacity(counts.iter().sum());
        for (i, (c, j)) in constraints.iter().zip(&jets).enumerate() {
            let (f, g, h) = jet_duals(j, d);
            for r in dual_residuals(c, baseline, &f, &g, &h) {
                out.values.push(r.v);
                out.owner.push(i);
                adjoints.push(PointJet {
                    value: r.d[0],
                    grad: r.d[1..1 + d].to_vec(),
                    pairs: r.d[1 + d..1 + d + np].to_vec(),
                });
            }
        }
        let (gz, gx) = self.kernel.backward_points(ws, &adjoints);
        for (k, (gz, gx)) in gz.into_iter().zip(gx).enumerate() {
            out.d_theta.extend(gz);
            match constraints[out.owner[k]].kind {
                Kind::Floating => out.d_x.extend(gx),
                _ => out.d_x.extend(std::iter::repeat_n(0.0, d)),
            }
        }
        out
    }
}
