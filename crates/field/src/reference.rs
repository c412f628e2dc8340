//! The reference path: `f`, `∇ₓf` and `∇ₓ²f` through burn autodiff itself, by
//! stacking `Autodiff` backends (docs/method.md, "Derivatives"). It works for every field written with
//! tensor ops, so a new primitive needs no hand-written derivative.
//!
//! With `L1 = Autodiff<B>`, `L2 = Autodiff<L1>`, `L3 = Autodiff<L2>`: the points
//! are leaves at L2 and L3; `f` is built at L3; one L3 backward gives `g` as an L2
//! tensor that still depends on `x`; one L2 backward of `Σₖ gₖ` (on D copies of the
//! points, copy `k` selecting component `k`) gives every Hessian row at L1. Every
//! result is an L1 tensor that is still differentiable in θ and `x` (set them as
//! L1 leaves), which is what the editor minimises.

use crate::Field;
use crate::tensor::TensorBatch;
use burn_autodiff::Autodiff;
use burn_backend::{
    AutodiffBackend, Backend, FloatDType, Shape, Slice, TensorMetadata, ops::FloatTensorOps,
    tensor::FloatTensor,
};
use burn_flex::Flex;

/// Value, gradient and Hessian at `N` points: each entry a `[N]` tensor; the
/// Hessian row-major `dim × dim`.
pub struct Jet<B: Backend> {
    pub value: FloatTensor<B>,
    pub grad: Vec<FloatTensor<B>>,
    pub hess: Vec<FloatTensor<B>>,
}

fn copy<B: Backend>(t: FloatTensor<B>, k: usize, n: usize) -> FloatTensor<B> {
    B::float_slice(
        t,
        &[Slice {
            start: (k * n) as isize,
            end: Some(((k + 1) * n) as isize),
            step: 1,
        }],
    )
}

fn or_zeros<B: Backend>(g: Option<FloatTensor<B>>, like: &FloatTensor<B>) -> FloatTensor<B> {
    g.unwrap_or_else(|| {
        B::float_zeros(like.shape(), &like.device(), FloatDType::from(like.dtype()))
    })
}

/// `f`, `∇ₓf`, `∇ₓ²f` of `field` at points `xs` (`dim` tensors `[N]`) with `theta`,
/// all on level 1 (`Autodiff<B>`) and differentiable there.
pub fn jet<B: Backend, F: Field>(
    field: &F,
    theta: &[FloatTensor<Autodiff<B>>],
    xs: &[FloatTensor<Autodiff<B>>],
) -> Jet<Autodiff<B>> {
    type L1<B> = Autodiff<B>;
    type L2<B> = Autodiff<L1<B>>;
    type L3<B> = Autodiff<L2<B>>;
    let d = xs.len();
    let n = xs[0].shape().dims::<1>()[0];
    // D copies of the points: copy k carries the k-th Hessian row.
    let x2: Vec<FloatTensor<L2<B>>> = xs
        .iter()
        .map(|c| {
            L2::<B>::float_set_require_grad(
                L2::<B>::from_inner(L1::<B>::float_cat(vec![c.clone(); d], 0)),
                true,
            )
        })
        .collect();
    let x3: Vec<FloatTensor<L3<B>>> = x2
        .iter()
        .map(|c| L3::<B>::float_set_require_grad(L3::<B>::from_inner(c.clone()), true))
        .collect();
    let theta3: Vec<FloatTensor<L3<B>>> = theta
        .iter()
        .map(|t| L3::<B>::from_inner(L2::<B>::from_inner(t.clone())))
        .collect();
    let f3 = field.eval::<L3<B>>(&theta3, &x3);
    let value = copy::<L1<B>>(L2::<B>::inner(L3::<B>::inner(f3.clone())), 0, n);
    let grads3 = L3::<B>::backward(L3::<B>::float_sum(f3));
    let g2: Vec<FloatTensor<L2<B>>> = x3
        .iter()
        .zip(&x2)
        .map(|(c3, c2)| or_zeros::<L2<B>>(L3::<B>::grad(c3, &grads3), c2))
        .collect();
    let grad: Vec<FloatTensor<L1<B>>> = g2
        .iter()
        .map(|g| copy::<L1<B>>(L2::<B>::inner(g.clone()), 0, n))
        .collect();
    let s = g2
        .iter()
        .enumerate()
        .map(|(k, g)| L2::<B>::float_sum(copy::<L2<B>>(g.clone(), k, n)))
        .reduce(L2::<B>::float_add)
        .expect("at least one coordinate");
    let grads2 = L2::<B>::backward(s);
    let rows: Vec<FloatTensor<L1<B>>> = x2
        .iter()
        .map(|c2| or_zeros::<L1<B>>(L2::<B>::grad(c2, &grads2), &L2::<B>::inner(c2.clone())))
        .collect();
    // rows[c] at copy k = ∂g_k/∂x_c = H[k][c].
    let mut hess = Vec::with_capacity(d * d);
    for k in 0..d {
        for row in &rows {
            hess.push(copy::<L1<B>>(row.clone(), k, n));
        }
    }
    Jet { value, grad, hess }
}

/// Plain numbers of the differential quantities at one point.
#[derive(Clone, Debug, PartialEq)]
pub struct PointDerivatives {
    pub value: f64,
    pub grad: Vec<f64>,
    /// Row-major `dim × dim`.
    pub hess: Vec<f64>,
}

/// `f`, `∇f`, `∇²f` at `points` (each `dim` numbers), in f64 on the flex backend.
pub fn derivatives<F: Field>(
    field: &F,
    theta: &[f64],
    points: &[Vec<f64>],
) -> Vec<PointDerivatives> {
    derivatives_by(field, theta, points, false)
}

/// As [`derivatives`], through the field's fast path when `fast` (and it has one).
pub fn derivatives_by<F: Field>(
    field: &F,
    theta: &[f64],
    points: &[Vec<f64>],
    fast: bool,
) -> Vec<PointDerivatives> {
    type L1 = Autodiff<Flex>;
    let dev = Default::default();
    let d = field.dim();
    let n = points.len();
    if n == 0 {
        return Vec::new();
    }
    let xs = point_columns::<L1>(points, d, &dev, FloatDType::F64);
    let th = split_theta::<L1>(field, theta, &dev);
    let j = match fast {
        true => field
            .fast_jet::<L1>(&th, &xs)
            .unwrap_or_else(|| jet::<Flex, F>(field, &th, &xs)),
        false => jet::<Flex, F>(field, &th, &xs),
    };
    let read = |t: FloatTensor<L1>| TensorBatch::<Flex>(L1::inner(t)).to_f64();
    let value = read(j.value);
    let grad: Vec<Vec<f64>> = j.grad.into_iter().map(read).collect();
    let hess: Vec<Vec<f64>> = j.hess.into_iter().map(read).collect();
    (0..n)
        .map(|i| PointDerivatives {
            value: value[i],
            grad: grad.iter().map(|g| g[i]).collect(),
            hess: hess.iter().map(|h| h[i]).collect(),
        })
        .collect()
}

/// The points' coordinates as one column tensor per axis, on `B` in `dtype`.
pub fn point_columns<B: Backend>(
    points: &[Vec<f64>],
    dim: usize,
    device: &B::Device,
    dtype: FloatDType,
) -> Vec<FloatTensor<B>> {
    (0..dim)
        .map(|c| {
            let column: Vec<f64> = points.iter().map(|p| p[c]).collect();
            TensorBatch::<B>::from_f64(&column, device, dtype).0
        })
        .collect()
}

/// θ cut into the field's tensors, on `B` in f64.
pub fn split_theta<B: Backend>(
    field: &impl Field,
    theta: &[f64],
    device: &B::Device,
) -> Vec<FloatTensor<B>> {
    split_theta_as::<B>(field, theta, device, FloatDType::F64)
}

/// θ cut into the field's tensors, on `B` in the given precision.
pub fn split_theta_as<B: Backend>(
    field: &impl Field,
    theta: &[f64],
    device: &B::Device,
    dtype: FloatDType,
) -> Vec<FloatTensor<B>> {
    let mut out = Vec::new();
    let mut at = 0;
    for len in field.theta_split() {
        let t = TensorBatch::<B>::from_f64(&theta[at..at + len], device, dtype).0;
        out.push(B::float_reshape(t, Shape::new([len])));
        at += len;
    }
    out
}
