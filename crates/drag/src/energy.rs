//! The edit energy (SPEC §3, eqs. 1–7) as one burn graph on the reference path:
//! `E = Σ w_L (f(θ,q) − f(θ₀,p))² + w_O (1 − (n·n₀)²) + w_T (1 − (n·R n₀)²)
//!      + w_K Σᵢ (κᵢ − α κᵢ⁰)²`, with its gradient in θ and in the floating points.

use crate::constraint::{Constraint, Kind};
use burn_autodiff::Autodiff;
use burn_backend::{AutodiffBackend, FloatDType, ops::FloatTensorOps, tensor::FloatTensor};
use burn_flex::Flex;
use idrag_field::Field;
use idrag_field::curvature::{curvatures, normal};
use idrag_field::dual::Dual;
use idrag_field::reference::{jet, split_theta_as};
use idrag_field::tensor::T;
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
    let constant = |v: &[f64]| v.iter().map(|&x| Dual::constant(x)).collect();
    let targets = Targets {
        f0: Dual::constant(c.f0),
        n0: constant(&c.n0),
        tilted_n0: constant(&c.tilted_n0),
        kappa: c
            .k0
            .iter()
            .map(|k| Dual::constant(c.terms.alpha * k))
            .collect(),
    };
    let (t, k) = terms(f, g, h, &targets);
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

/// Evaluates `E` at θ and the constraint points `xs`, with gradients.
pub fn evaluate<F: Field>(
    field: &F,
    constraints: &[Constraint],
    theta: &[f64],
    xs: &[Vec<f64>],
    baseline: bool,
    fast: bool,
    dtype: FloatDType,
) -> Evaluation {
    let dev = Default::default();
    let dim = field.dim();
    let m = constraints.len();
    let th: Vec<FloatTensor<L1>> = split_theta_as::<L1>(field, theta, &dev, dtype)
        .into_iter()
        .map(|t| L1::float_set_require_grad(t, true))
        .collect();
    let col = |f: &dyn Fn(usize) -> f64| {
        T::<L1>::from_f64(&(0..m).map(f).collect::<Vec<_>>(), &dev, dtype)
    };
    let x: Vec<FloatTensor<L1>> = (0..dim)
        .map(|c| L1::float_set_require_grad(col(&|i| xs[i][c]).0, true))
        .collect();
    let j = match fast {
        true => field
            .fast_jet::<L1>(&th, &x)
            .unwrap_or_else(|| jet::<Flex, F>(field, &th, &x)),
        false => jet::<Flex, F>(field, &th, &x),
    };
    let f = T(j.value);
    let g: Vec<T<L1>> = j.grad.into_iter().map(T).collect();
    let h: Vec<T<L1>> = j.hess.into_iter().map(T).collect();
    let targets = Targets {
        f0: col(&|i| constraints[i].f0),
        n0: (0..dim).map(|c| col(&|i| constraints[i].n0[c])).collect(),
        tilted_n0: (0..dim)
            .map(|c| col(&|i| constraints[i].tilted_n0[c]))
            .collect(),
        kappa: (0..constraints.first().map_or(0, |c| c.k0.len()))
            .map(|r| col(&|i| constraints[i].terms.alpha * constraints[i].k0[r]))
            .collect(),
    };
    let ([e_l, e_o, e_t, e_k], k) = terms(&f, &g, &h, &targets);
    let w = |t: usize| col(&|i| weights(&constraints[i], baseline)[t]);
    let total = w(0) * e_l.clone() + w(1) * e_o.clone() + w(2) * e_t.clone() + w(3) * e_k.clone();
    let total = L1::float_sum(total.0);
    let read = |t: &T<L1>| T::<Flex>(L1::inner(t.0.clone())).to_f64();
    let (vl, vo, vt, vk) = (read(&e_l), read(&e_o), read(&e_t), read(&e_k));
    let values = read(&f);
    let per_point = |cols: &[T<L1>]| -> Vec<Vec<f64>> {
        let cols: Vec<Vec<f64>> = cols.iter().map(read).collect();
        (0..m)
            .map(|i| cols.iter().map(|c| c[i]).collect())
            .collect()
    };
    let (gradients, hessians) = (per_point(&g), per_point(&h));
    let kv: Vec<Vec<f64>> = k.iter().map(read).collect();
    let energy = T::<Flex>(L1::inner(total.clone())).to_f64()[0];
    let grads = L1::backward(total);
    let mut grad_theta = Vec::with_capacity(theta.len());
    for (t, len) in th.iter().zip(field.theta_split()) {
        match L1::grad(t, &grads) {
            Some(g) => grad_theta.extend(T::<Flex>(g).to_f64()),
            None => grad_theta.extend(std::iter::repeat_n(0.0, len)),
        }
    }
    let gx: Vec<Vec<f64>> = x
        .iter()
        .map(|c| {
            L1::grad(c, &grads)
                .map(|g| T::<Flex>(g).to_f64())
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
