//! The edit energy (the paper's eqs. 1–7; docs/method.md, "Energies") as one burn graph on the reference path:
//! `E = Σ w_L (f(θ,q) − f(θ₀,p))² + w_O (1 − (n·n₀)²) + w_T (1 − (n·R n₀)²)
//!      + w_K Σᵢ (κᵢ − α κᵢ⁰)²`, with its gradient in θ and in the floating points.

use crate::constraint::{Constraint, Kind};
use crate::path::At;
use burn_autodiff::Autodiff;
use burn_backend::{AutodiffBackend, FloatDType, ops::FloatTensorOps, tensor::FloatTensor};
use burn_flex::Flex;
use idrag_field::Field;
use idrag_field::curvature::{curvatures, normal};
use idrag_field::dual::Dual;
use idrag_field::reference::{jet, split_theta_as};
use idrag_field::tensor::TensorBatch;
use idrag_shape::Real;
use serde::Serialize;

type L1 = Autodiff<Flex>;

/// The terms of one constraint, unweighted.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct TermValues {
    pub level_set: f64,
    pub orientation: f64,
    pub tilt: f64,
    pub curvature: f64,
}

/// The energy at (θ, x) with what the report needs.
#[derive(Clone, Debug)]
pub struct Evaluation {
    pub energy: f64,
    pub terms: Vec<TermValues>,
    /// `f(θ, x)` at each constraint's point.
    pub values: Vec<f64>,
    /// `∇ₓf` at each point.
    pub gradients: Vec<Vec<f64>>,
    /// `∇ₓ²f` at each point, row-major.
    pub hessians: Vec<Vec<f64>>,
    pub curvatures: Vec<Vec<f64>>,
    pub grad_theta: Vec<f64>,
    /// `∂E/∂x` at each constraint's point (used for floating points only).
    pub grad_x: Vec<Vec<f64>>,
}

/// What a constraint's terms compare with: `f(θ₀, p)`, `n₀`, the tilted `n₀` and
/// the curvature targets `α κ⁰`.
pub(crate) struct Targets<R> {
    pub f0: R,
    pub n0: Vec<R>,
    pub tilted_n0: Vec<R>,
    pub kappa: Vec<R>,
}

/// The unweighted terms `[level set, orientation, tilt, curvature]` (eqs. 1–7) and
/// the curvatures, from `f`, `∇f` and `∇²f` (row-major) at the evaluation point.
/// Written once over [`Real`]: tensor columns (one row per constraint) on the burn
/// paths, dual numbers on the kernel path.
pub(crate) fn terms<R: Real>(f: &R, g: &[R], h: &[R], t: &Targets<R>) -> ([R; 4], Vec<R>) {
    let n = normal(g);
    let k = curvatures(g, h);
    let dot = |a: &[R], b: &[R]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| x.clone() * y.clone())
            .reduce(|p, q| p + q)
            .expect("dim ≥ 2")
    };
    let e_l = (f.clone() - t.f0.clone()).sq();
    let e_o = -dot(&n, &t.n0).sq() + f.lit(1.0);
    let e_t = -dot(&n, &t.tilted_n0).sq() + f.lit(1.0);
    let e_k = k
        .iter()
        .zip(&t.kappa)
        .map(|(a, b)| (a.clone() - b.clone()).sq())
        .reduce(|p, q| p + q)
        .expect("at least one curvature");
    ([e_l, e_o, e_t, e_k], k)
}

/// One constraint's weighted energy as a dual number, with its unweighted terms and
/// its curvatures, from `f`, `∇f` and `∇²f` (row-major) at its point as duals: what
/// the kernel and the procedural jets paths each need per constraint. Terms whose
/// weight is zero are left out of the total (their inputs may not have been computed).
pub(crate) fn dual_energy<const N: usize>(
    c: &Constraint,
    baseline: bool,
    f: &Dual<N>,
    g: &[Dual<N>],
    h: &[Dual<N>],
) -> (Dual<N>, TermValues, Vec<f64>) {
    let (t, k) = terms(f, g, h, &targets_of(c, f));
    let total = t
        .iter()
        .zip(weights(c, baseline))
        .filter(|(_, w)| *w != 0.0)
        .fold(Dual::constant(0.0), |a, (t, w)| a + t.mul_c(w));
    let values = TermValues {
        level_set: t[0].v,
        orientation: t[1].v,
        tilt: t[2].v,
        curvature: t[3].v,
    };
    (total, values, k.iter().map(|k| k.v).collect())
}

/// Weights with the baseline applied: level-set terms only (libfive's drag).
pub(crate) fn weights(c: &Constraint, baseline: bool) -> [f64; 4] {
    let t = &c.terms;
    if baseline {
        [t.level_set, 0.0, 0.0, 0.0]
    } else {
        [t.level_set, t.orientation, t.tilt, t.curvature]
    }
}

/// θ and a batch of points as tracked tensors (one column per coordinate), and the
/// field's value, gradient and Hessian there on the path asked for: what
/// [`evaluate`] and [`residuals`] differentiate.
struct Tracked {
    theta: Vec<FloatTensor<L1>>,
    x: Vec<FloatTensor<L1>>,
    f: TensorBatch<L1>,
    g: Vec<TensorBatch<L1>>,
    h: Vec<TensorBatch<L1>>,
}

impl Tracked {
    fn new<F: Field>(
        field: &F,
        theta: &[f64],
        points: &[Vec<f64>],
        fast: bool,
        dtype: FloatDType,
    ) -> Tracked {
        let dev = Default::default();
        let th: Vec<FloatTensor<L1>> = split_theta_as::<L1>(field, theta, &dev, dtype)
            .into_iter()
            .map(|t| L1::float_set_require_grad(t, true))
            .collect();
        let x: Vec<FloatTensor<L1>> = (0..field.dim())
            .map(|c| {
                let column: Vec<f64> = points.iter().map(|p| p[c]).collect();
                L1::float_set_require_grad(
                    TensorBatch::<L1>::from_f64(&column, &dev, dtype).0,
                    true,
                )
            })
            .collect();
        let j = match fast {
            true => field
                .fast_jet::<L1>(&th, &x)
                .unwrap_or_else(|| jet::<Flex, F>(field, &th, &x)),
            false => jet::<Flex, F>(field, &th, &x),
        };
        Tracked {
            theta: th,
            x,
            f: TensorBatch(j.value),
            g: j.grad.into_iter().map(TensorBatch).collect(),
            h: j.hess.into_iter().map(TensorBatch).collect(),
        }
    }

    /// `∂/∂θ` of what `grads` differentiated, in θ's order (zeros where θ's part
    /// did not enter).
    fn theta_gradient<F: Field>(
        &self,
        field: &F,
        grads: &<L1 as AutodiffBackend>::Gradients,
    ) -> Vec<f64> {
        let mut out = Vec::new();
        for (t, len) in self.theta.iter().zip(field.theta_split()) {
            match L1::grad(t, grads) {
                Some(g) => out.extend(TensorBatch::<Flex>(g).to_f64()),
                None => out.extend(std::iter::repeat_n(0.0, len)),
            }
        }
        out
    }
}

/// Evaluates `E` at `at` (θ and the constraint points), with gradients.
pub fn evaluate<F: Field>(field: &F, at: At<'_>, fast: bool, dtype: FloatDType) -> Evaluation {
    let (constraints, theta, xs, baseline) = (at.constraints, at.theta, at.xs, at.baseline);
    let dev = Default::default();
    let dim = field.dim();
    let m = constraints.len();
    let col = |f: &dyn Fn(usize) -> f64| {
        TensorBatch::<L1>::from_f64(&(0..m).map(f).collect::<Vec<_>>(), &dev, dtype)
    };
    let tracked = Tracked::new(field, theta, xs, fast, dtype);
    let (f, g, h, x) = (&tracked.f, &tracked.g, &tracked.h, &tracked.x);
    let targets = Targets {
        f0: col(&|i| constraints[i].f0),
        n0: (0..dim).map(|c| col(&|i| constraints[i].n0[c])).collect(),
        tilted_n0: (0..dim)
            .map(|c| col(&|i| constraints[i].tilted_n0[c]))
            .collect(),
        kappa: {
            let kappa: Vec<Vec<f64>> = constraints.iter().map(|c| c.curvature_target()).collect();
            (0..constraints.first().map_or(0, |c| c.k0.len()))
                .map(|r| col(&|i| kappa[i][r]))
                .collect()
        },
    };
    let ([e_l, e_o, e_t, e_k], k) = terms(f, g, h, &targets);
    let w = |t: usize| col(&|i| weights(&constraints[i], baseline)[t]);
    let total = w(0) * e_l.clone() + w(1) * e_o.clone() + w(2) * e_t.clone() + w(3) * e_k.clone();
    let total = L1::float_sum(total.0);
    let read = |t: &TensorBatch<L1>| TensorBatch::<Flex>(L1::inner(t.0.clone())).to_f64();
    let (vl, vo, vt, vk) = (read(&e_l), read(&e_o), read(&e_t), read(&e_k));
    let values = read(f);
    let per_point = |cols: &[TensorBatch<L1>]| -> Vec<Vec<f64>> {
        let cols: Vec<Vec<f64>> = cols.iter().map(read).collect();
        (0..m)
            .map(|i| cols.iter().map(|c| c[i]).collect())
            .collect()
    };
    let (gradients, hessians) = (per_point(g), per_point(h));
    let kv: Vec<Vec<f64>> = k.iter().map(read).collect();
    let energy = TensorBatch::<Flex>(L1::inner(total.clone())).to_f64()[0];
    let grads = L1::backward(total);
    let grad_theta = tracked.theta_gradient(field, &grads);
    let gx: Vec<Vec<f64>> = x
        .iter()
        .map(|c| {
            L1::grad(c, &grads)
                .map(|g| TensorBatch::<Flex>(g).to_f64())
                .unwrap_or(vec![0.0; m])
        })
        .collect();
    Evaluation {
        energy,
        terms: (0..m)
            .map(|i| TermValues {
                level_set: vl[i],
                orientation: vo[i],
                tilt: vt[i],
                curvature: vk[i],
            })
            .collect(),
        values,
        gradients,
        hessians,
        curvatures: (0..m).map(|i| kv.iter().map(|r| r[i]).collect()).collect(),
        grad_theta,
        grad_x: (0..m)
            .map(|i| {
                if constraints[i].kind == Kind::Floating {
                    gx.iter().map(|c| c[i]).collect()
                } else {
                    vec![0.0; dim]
                }
            })
            .collect(),
    }
}

/// The residuals `r` of an edit with `E = |r|²` and their Jacobians, for
/// Levenberg–Marquardt (docs/method.md, see [`residual_terms`] for the layout).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Residuals {
    /// `r`, constraint by constraint.
    pub values: Vec<f64>,
    /// The constraint each residual belongs to.
    pub owner: Vec<usize>,
    /// `∂r/∂θ`, row-major `[values.len(), θ.len()]` (empty when not asked for).
    pub d_theta: Vec<f64>,
    /// `∂r/∂x` at the residual's own point, row-major `[values.len(), dim]`: the
    /// floating points' columns (zeros for drags and pins; empty when not asked for).
    pub d_x: Vec<f64>,
}

impl Residuals {
    /// `|r|²`, the edit's energy.
    pub fn energy(&self) -> f64 {
        self.values.iter().map(|r| r * r).sum()
    }
}

/// One constraint's residuals, in this order and only for terms of non-zero weight:
/// level set `√w_L (f − f₀)`; orientation `√w_O (n × n₀)`; tilt `√w_T (n × R n₀)`;
/// curvature `√w_K (κᵢ − α κᵢ⁰)`. The cross product (a scalar in 2D, three numbers in
/// 3D) has `|n × n₀|² = 1 − (n · n₀)²` for unit vectors, so `Σ r² = E_C` exactly
/// (eqs. 1, 3–5): Levenberg–Marquardt minimises the same energy as Adam.
pub(crate) fn residual_terms<R: Real>(
    f: &R,
    g: &[R],
    h: &[R],
    t: &Targets<R>,
    w: [f64; 4],
) -> Vec<R> {
    let cross = |a: &[R], b: &[R]| -> Vec<R> {
        match a.len() {
            2 => vec![a[0].clone() * b[1].clone() - a[1].clone() * b[0].clone()],
            _ => vec![
                a[1].clone() * b[2].clone() - a[2].clone() * b[1].clone(),
                a[2].clone() * b[0].clone() - a[0].clone() * b[2].clone(),
                a[0].clone() * b[1].clone() - a[1].clone() * b[0].clone(),
            ],
        }
    };
    let mut out = Vec::new();
    if w[0] != 0.0 {
        out.push((f.clone() - t.f0.clone()).mul_c(w[0].sqrt()));
    }
    let need_n = w[1] != 0.0 || w[2] != 0.0;
    let n = if need_n { normal(g) } else { Vec::new() };
    if w[1] != 0.0 {
        out.extend(cross(&n, &t.n0).into_iter().map(|r| r.mul_c(w[1].sqrt())));
    }
    if w[2] != 0.0 {
        out.extend(
            cross(&n, &t.tilted_n0)
                .into_iter()
                .map(|r| r.mul_c(w[2].sqrt())),
        );
    }
    if w[3] != 0.0 {
        let k = curvatures(g, h);
        out.extend(
            k.into_iter()
                .zip(&t.kappa)
                .map(|(a, b)| (a - b.clone()).mul_c(w[3].sqrt())),
        );
    }
    out
}

/// How many residuals a constraint has in `dim` dimensions (see [`residual_terms`]).
pub(crate) fn residual_count(c: &Constraint, baseline: bool, dim: usize) -> usize {
    let w = weights(c, baseline);
    let (cross, kappa) = if dim == 2 { (1, 1) } else { (3, 2) };
    [1, cross, cross, kappa]
        .iter()
        .zip(w)
        .filter(|(_, w)| *w != 0.0)
        .map(|(n, _)| n)
        .sum()
}

/// A constraint's comparison targets as constants of any [`Real`] like `like`.
pub(crate) fn targets_of<R: Real>(c: &Constraint, like: &R) -> Targets<R> {
    let constant = |v: &[f64]| v.iter().map(|&x| like.lit(x)).collect();
    Targets {
        f0: like.lit(c.f0),
        n0: constant(&c.n0),
        tilted_n0: constant(&c.tilted_n0),
        kappa: c
            .curvature_target()
            .into_iter()
            .map(|k| like.lit(k))
            .collect(),
    }
}

/// One constraint's residuals as dual numbers, from `f`, `∇f` and `∇²f` (row-major)
/// as duals: what the kernel and the procedural jets paths each need per constraint.
pub(crate) fn dual_residuals<const N: usize>(
    c: &Constraint,
    baseline: bool,
    f: &Dual<N>,
    g: &[Dual<N>],
    h: &[Dual<N>],
) -> Vec<Dual<N>> {
    residual_terms(f, g, h, &targets_of(c, f), weights(c, baseline))
}

/// The residuals at θ and the points `xs` on burn autodiff (the reference and fast
/// paths): one graph per constraint for the values, and with `jacobian` one more per
/// residual (a graph is consumed by its backward pass), so this is the reference
/// the kernels' Jacobians are checked against, not a fast path.
pub fn residuals<F: Field>(
    field: &F,
    at: At<'_>,
    fast: bool,
    dtype: FloatDType,
    jacobian: bool,
) -> Residuals {
    let (constraints, theta, xs, baseline) = (at.constraints, at.theta, at.xs, at.baseline);
    // θ and the one point of constraint `i` as tracked tensors, and its residuals.
    let graph = |i: usize| {
        let t = Tracked::new(field, theta, std::slice::from_ref(&xs[i]), fast, dtype);
        let c = &constraints[i];
        let r = residual_terms(&t.f, &t.g, &t.h, &targets_of(c, &t.f), weights(c, baseline));
        (t, r)
    };
    let read = |t: &FloatTensor<L1>| TensorBatch::<Flex>(L1::inner(t.clone())).to_f64()[0];
    let mut out = Residuals::default();
    for i in 0..constraints.len() {
        let (_, r) = graph(i);
        for v in &r {
            out.values.push(read(&v.0));
            out.owner.push(i);
        }
        if !jacobian {
            continue;
        }
        for k in 0..r.len() {
            let (t, r) = graph(i);
            let grads = L1::backward(r[k].0.clone());
            out.d_theta.extend(t.theta_gradient(field, &grads));
            for c in &t.x {
                let g = match constraints[i].kind {
                    Kind::Floating => {
                        L1::grad(c, &grads).map_or(0.0, |g| TensorBatch::<Flex>(g).to_f64()[0])
                    }
                    _ => 0.0,
                };
                out.d_x.push(g);
            }
        }
    }
    out
}
