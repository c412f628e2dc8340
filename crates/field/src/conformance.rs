//! The conformance suite every [`Field`] kind runs: values and derivatives against
//! central finite differences, curvatures against exact answers (docs/method.md, "Derivatives"), θ
//! derivatives of a curvature energy against finite differences in θ, far points.

use crate::curvature::curvatures;
use crate::reference::{derivatives, jet, point_columns, split_theta};
use crate::tensor::TensorBatch;
use crate::{Field, NeuralField, ProceduralField, probe};
use burn_autodiff::Autodiff;
use burn_backend::{AutodiffBackend, FloatDType, ops::FloatTensorOps, tensor::FloatTensor};
use burn_flex::Flex;
use idrag_shape::Real;
use idrag_shape::families::builtin;

type L1 = Autodiff<Flex>;

fn field(name: &str, overrides: &[(&str, f64)]) -> ProceduralField {
    let m = builtin(name).unwrap();
    let o: Vec<(String, f64)> = overrides.iter().map(|(n, v)| (n.to_string(), *v)).collect();
    let theta = m.with_overrides(&o).unwrap();
    ProceduralField::new(m, theta)
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + b.abs())
}

/// Gradient and Hessian (row-major) of the plain value by central differences.
fn fd<F: Field>(f: &F, theta: &[f64], x: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let value = |p: &[f64]| f.value(theta, p);
    let d = &crate::probe_by_differences(x.len(), &value, &[x.to_vec()], 1e-4)[0];
    (d.gradient.clone(), d.hessian.concat())
}

/// A curvature energy `Σ f² + Σ κᵢ` at points, and its θ gradient by autodiff.
fn energy_and_grad<F: Field>(f: &F, theta: &[f64], points: &[Vec<f64>]) -> (f64, Vec<f64>) {
    let dev = Default::default();
    let th: Vec<FloatTensor<L1>> = split_theta::<L1>(f, theta, &dev)
        .into_iter()
        .map(|t| L1::float_set_require_grad(t, true))
        .collect();
    let xs = point_columns::<L1>(points, f.dim(), &dev, FloatDType::F64);
    let j = jet::<Flex, F>(f, &th, &xs);
    let g: Vec<TensorBatch<L1>> = j.grad.into_iter().map(TensorBatch).collect();
    let h: Vec<TensorBatch<L1>> = j.hess.into_iter().map(TensorBatch).collect();
    let mut e = TensorBatch(j.value).sq();
    for k in curvatures(&g, &h) {
        e = e + k;
    }
    let total = L1::float_sum(e.0);
    let value = TensorBatch::<Flex>(L1::inner(total.clone())).to_f64()[0];
    let grads = L1::backward(total);
    let mut out = Vec::new();
    for t in &th {
        out.extend(
            L1::grad(t, &grads)
                .map(|g| TensorBatch::<Flex>(g).to_f64())
                .unwrap_or_default(),
        );
    }
    (value, out)
}

fn plain_energy<F: Field>(f: &F, theta: &[f64], points: &[Vec<f64>]) -> f64 {
    derivatives(f, theta, points)
        .iter()
        .map(|d| d.value * d.value + curvatures(&d.grad, &d.hess).iter().sum::<f64>())
        .sum()
}

/// The suite: derivatives at `points` against finite differences, and `∂E/∂θ`.
pub fn conformance<F: Field>(f: &F, points: &[Vec<f64>], tol: f64) {
    let theta = f.theta0();
    for (p, d) in points.iter().zip(derivatives(f, &theta, points)) {
        assert!(
            close(d.value, f.value(&theta, p), 1e-9),
            "{}: value at {p:?}",
            f.describe()
        );
        let (g, h) = fd(f, &theta, p);
        for (a, b) in d.grad.iter().zip(&g) {
            assert!(
                close(*a, *b, tol),
                "{}: gradient at {p:?}: {:?} vs {g:?}",
                f.describe(),
                d.grad
            );
        }
        for (a, b) in d.hess.iter().zip(&h) {
            assert!(
                close(*a, *b, 100.0 * tol),
                "{}: Hessian at {p:?}: {:?} vs {h:?}",
                f.describe(),
                d.hess
            );
        }
    }
    let (_, grad) = energy_and_grad(f, &theta, points);
    assert_eq!(grad.len(), theta.len());
    let h = 1e-5;
    for i in 0..theta.len() {
        let (mut a, mut b) = (theta.clone(), theta.clone());
        a[i] += h;
        b[i] -= h;
        let fdv = (plain_energy(f, &a, points) - plain_energy(f, &b, points)) / (2.0 * h);
        assert!(
            close(grad[i], fdv, 100.0 * tol),
            "{}: ∂E/∂θ{i} {} vs {fdv}",
            f.describe(),
            grad[i]
        );
    }
    // Far from the shape everything stays finite.
    for pd in derivatives(f, &theta, &[vec![40.0; f.dim()]]) {
        assert!(pd.value.is_finite() && pd.grad.iter().chain(&pd.hess).all(|v| v.is_finite()));
    }
}

#[test]
fn exact_curvatures_of_analytic_shapes() {
    let k =
        |f: &ProceduralField, p: &[f64]| probe(f, &f.theta0(), &[p.to_vec()])[0].curvatures.clone();
    let cases: Vec<(ProceduralField, Vec<f64>, Vec<f64>)> = vec![
        (
            field("sphere", &[("radius", 0.5)]),
            vec![0.0, 0.3, 0.4],
            vec![2.0, 2.0],
        ),
        (
            field("cylinder", &[("radius", 0.25)]),
            vec![0.25, 0.7, 0.0],
            vec![4.0, 0.0],
        ),
        (
            field("torus", &[("major", 0.5), ("minor", 0.2)]),
            vec![0.7, 0.0, 0.0],
            vec![5.0, 1.0 / 0.7],
        ),
        (
            field("torus", &[("major", 0.5), ("minor", 0.2)]),
            vec![0.0, 0.0, -0.3],
            vec![5.0, -1.0 / 0.3],
        ),
        (
            field("circle", &[("radius", 0.4)]),
            vec![0.0, -0.4],
            vec![2.5],
        ),
    ];
    for (f, p, want) in &cases {
        let got = k(f, p);
        for (a, b) in got.iter().zip(want) {
            assert!(
                close(*a, *b, 1e-6),
                "{}: at {p:?} got {got:?}, want {want:?}",
                f.describe()
            );
        }
    }
    // A box rounded by ρ = 0.1 on its z edge: (1/ρ, 0).
    let f = field(
        "rounded-box",
        &[("hx", 0.4), ("hy", 0.3), ("hz", 0.2), ("radius", 0.1)],
    );
    let c = 0.1 / 2f64.sqrt();
    let got = k(&f, &[0.3 + c, 0.2 + c, 0.0]);
    assert!(close(got[0], 10.0, 1e-6) && got[1].abs() < 1e-5, "{got:?}");
}

#[test]
fn procedural_fields_conform() {
    conformance(
        &field("sphere", &[("radius", 0.5), ("cx", 0.1)]),
        &[vec![0.55, 0.2, 0.1], vec![-0.2, 0.1, 0.3]],
        1e-5,
    );
    conformance(&field("torus", &[]), &[vec![0.6, 0.1, 0.2]], 1e-5);
    conformance(
        &field("ellipse", &[]),
        &[vec![0.3, 0.2], vec![-0.1, 0.25]],
        1e-5,
    );
    conformance(&field("vase", &[]), &[vec![0.2, 0.1, 0.15]], 1e-4);
}

#[test]
fn neural_fields_conform() {
    for (dim, layers) in [(2, 3), (3, 2)] {
        let cfg = idrag_model::DecoderConfig::new(dim)
            .with_hidden(24)
            .with_layers(layers)
            .with_latent(4);
        let dec = cfg.init(&burn::tensor::Device::flex(), 11);
        let f = NeuralField::new(dec.to_plain(), vec![0.1, -0.2, 0.05, 0.3]);
        let pts: Vec<Vec<f64>> = (0..3)
            .map(|i| (0..dim).map(|c| 0.1 * (i + c) as f64 - 0.15).collect())
            .collect();
        conformance(&f, &pts, 1e-5);
    }
}

/// Both paths at once: values, gradients, Hessians and `∂(Σ κ)/∂θ`, `∂/∂x`.
fn both_paths<F: Field>(f: &F, points: &[Vec<f64>], dtype: FloatDType) -> [Vec<f64>; 2] {
    let dev = Default::default();
    let mut out = [Vec::new(), Vec::new()];
    for (k, o) in out.iter_mut().enumerate() {
        let theta = f.theta0();
        let mut at = 0;
        let th: Vec<FloatTensor<L1>> = f
            .theta_split()
            .into_iter()
            .map(|len| {
                at += len;
                L1::float_set_require_grad(
                    TensorBatch::<L1>::from_f64(&theta[at - len..at], &dev, dtype).0,
                    true,
                )
            })
            .collect();
        let xs: Vec<FloatTensor<L1>> = point_columns::<L1>(points, f.dim(), &dev, dtype)
            .into_iter()
            .map(|t| L1::float_set_require_grad(t, true))
            .collect();
        let j = if k == 0 {
            jet::<Flex, F>(f, &th, &xs)
        } else {
            f.fast_jet::<L1>(&th, &xs).expect("a fast path")
        };
        let read = |t: &FloatTensor<L1>| TensorBatch::<Flex>(L1::inner(t.clone())).to_f64();
        o.extend(read(&j.value));
        j.grad.iter().chain(&j.hess).for_each(|t| o.extend(read(t)));
        let g: Vec<TensorBatch<L1>> = j.grad.into_iter().map(TensorBatch).collect();
        let h: Vec<TensorBatch<L1>> = j.hess.into_iter().map(TensorBatch).collect();
        let e = curvatures(&g, &h).into_iter().reduce(|a, b| a + b).unwrap()
            + TensorBatch(j.value).sq();
        let grads = L1::backward(L1::float_sum(e.0));
        for t in th.iter().chain(&xs) {
            o.extend(TensorBatch::<Flex>(L1::grad(t, &grads).unwrap()).to_f64());
        }
    }
    out
}

#[test]
fn the_fast_path_agrees_with_the_reference_path() {
    let dev = burn::tensor::Device::flex();
    for cfg in [
        idrag_model::DecoderConfig::new(2)
            .with_hidden(32)
            .with_layers(3)
            .with_latent(4),
        idrag_model::DecoderConfig::new(3)
            .with_hidden(32)
            .with_layers(3)
            .with_latent(4),
        idrag_model::DecoderConfig {
            latent_in: Some(2),
            ..idrag_model::DecoderConfig::new(3)
                .with_hidden(40)
                .with_layers(4)
                .with_latent(4)
        },
    ] {
        let f = NeuralField::new(cfg.init(&dev, 5).to_plain(), vec![0.1, -0.2, 0.05, 0.3]);
        let pts: Vec<Vec<f64>> = (0..4)
            .map(|i| {
                (0..cfg.dim)
                    .map(|c| 0.13 * (i + 2 * c) as f64 - 0.3)
                    .collect()
            })
            .collect();
        let [r, fast] = both_paths(&f, &pts, FloatDType::F64);
        let [r32, fast32] = both_paths(&f, &pts, FloatDType::F32);
        assert_eq!(r.len(), fast.len());
        let scale = r.iter().map(|v| v.abs()).fold(0.0, f64::max);
        // In f32 both paths round differently; they agree to 1e-4 of the scale.
        for (a, b) in r32.iter().zip(&fast32) {
            assert!(
                (a - b).abs() <= 1e-4 * scale,
                "f32 {}: {a} vs {b} (scale {scale})",
                f.describe()
            );
        }
        for (a, b) in r.iter().zip(&fast) {
            assert!(
                (a - b).abs() <= 1e-9 * scale,
                "{}: {a} vs {b} (scale {scale})",
                f.describe()
            );
        }
    }
}
