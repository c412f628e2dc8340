//! The conformance suite every SIREN evaluator runs (in the spirit of fidget's
//! backend tests): on small decoders in 2D and 3D, with and without DeepSDF's
//! re-injected input and with and without Lipschitz clipping, an evaluator's values
//! agree with [`PlainMlp::eval`] in `f64` (the effective numbers, docs/training.md,
//! "The model"), and its `∇ₓf`, `∂f/∂z` and `∇ₓ²f`, where it has them, with central
//! finite differences of that evaluation.
//!
//! An evaluator implements [`SirenEvaluator`]; [`siren_conformance!`](crate::siren_conformance)
//! turns it into one test per quantity it claims. The evaluators of the toolkit
//! (burn's [`Decoder`], [`ShapeDecoder`](crate::ShapeDecoder), `idrag-field`'s kernel
//! and tensor jets, `idrag-train`'s fused step) each run it in their crate's tests.

use crate::{Decoder, DecoderConfig, LipschitzPenalty, PlainMlp};
use burn::module::Param;
use burn::tensor::{Device, Tensor, TensorData};

/// One decoder shape the suite runs on.
#[derive(Clone, Debug)]
pub struct Case {
    pub name: &'static str,
    pub config: DecoderConfig,
    /// Bounds between the layers' row sums, so that about half the columns clip.
    pub clip: bool,
}

/// The suite's decoders.
pub fn cases() -> Vec<Case> {
    let small = |dim| {
        DecoderConfig::new(dim)
            .with_hidden(24)
            .with_layers(3)
            .with_latent(4)
    };
    let reinjected = DecoderConfig {
        latent_in: Some(2),
        ..small(3).with_layers(4)
    };
    vec![
        Case {
            name: "2D, clipped",
            config: small(2).with_lipschitz(LipschitzPenalty::LogSum, 1e-4),
            clip: true,
        },
        Case {
            name: "3D",
            config: small(3).with_lipschitz(LipschitzPenalty::Off, 0.0),
            clip: false,
        },
        Case {
            name: "3D re-injected",
            config: reinjected
                .clone()
                .with_lipschitz(LipschitzPenalty::Off, 0.0),
            clip: false,
        },
        Case {
            name: "3D re-injected, clipped",
            config: reinjected.with_lipschitz(LipschitzPenalty::LogSum, 1e-4),
            clip: true,
        },
    ]
}

/// A decoder of `case` on `device` (plain or autodiff), its code and test points.
pub struct Subject {
    pub decoder: Decoder,
    pub mlp: PlainMlp,
    pub code: Vec<f64>,
    /// More points than one row chunk of the batched evaluators (256), and a ragged
    /// last chunk.
    pub points: Vec<Vec<f64>>,
}

impl Subject {
    pub fn new(case: &Case, device: &Device) -> Subject {
        let cfg = &case.config;
        let mut decoder = cfg.init(device, 5);
        if case.clip {
            for l in decoder.layers.iter_mut() {
                let r = crate::values(l.weight.val().abs().sum_dim(0));
                let mut sorted = r.clone();
                sorted.sort_by(f32::total_cmp);
                let mid = 0.5 * (sorted[(r.len() - 1) / 2] + sorted[r.len() / 2]);
                let c = (mid.exp() - 1.0).ln();
                l.bound =
                    Param::from_tensor(Tensor::from_data(TensorData::new(vec![c], [1]), device));
            }
        }
        let code = (0..cfg.latent)
            .map(|i| 0.2 * ((i as f64) * 1.3 + 0.4).sin())
            .collect();
        let points = (0..300)
            .map(|p| {
                (0..cfg.dim)
                    .map(|c| 0.9 * ((p * (c + 2)) as f64 * 0.731 + c as f64).sin())
                    .collect()
            })
            .collect();
        Subject {
            mlp: decoder.to_plain(),
            decoder,
            code,
            points,
        }
    }

    /// `f(z, x)` by the plain `f64` network.
    pub fn reference(&self, z: &[f64], x: &[f64]) -> f64 {
        let mut u = z.to_vec();
        u.extend_from_slice(x);
        self.mlp.eval(&u)
    }
}

/// What an evaluator computes for one decoder and code at rows of points. Each
/// quantity is optional; the suite checks those [`siren_conformance!`](crate::siren_conformance) names.
pub trait SirenEvaluator: Sized {
    /// Relative tolerance against the `f64` reference (an `f32` evaluator's rounding).
    const TOLERANCE: f64;
    /// The evaluator for `subject`'s decoder and code.
    fn new(subject: &Subject) -> Self;
    /// `f` at each point.
    fn values(&mut self, points: &[Vec<f64>]) -> Vec<f64>;
    /// `∇ₓf` at each point.
    fn gradients(&mut self, _points: &[Vec<f64>]) -> Option<Vec<Vec<f64>>> {
        None
    }
    /// `∂f/∂z` at each point.
    fn code_jacobians(&mut self, _points: &[Vec<f64>]) -> Option<Vec<Vec<f64>>> {
        None
    }
    /// `∇ₓ²f` at each point, row-major `dim × dim`.
    fn hessians(&mut self, _points: &[Vec<f64>]) -> Option<Vec<Vec<f64>>> {
        None
    }
}

/// The device the suite builds its decoders on.
pub fn device() -> Device {
    Device::flex()
}

fn assert_close(got: f64, want: f64, scale: f64, tol: f64, what: &str) {
    assert!(
        (got - want).abs() <= tol * scale.max(1.0),
        "{what}: {got} against {want}"
    );
}

/// Central differences of the reference at `x` in `z` (`of_code`) or in `x`.
fn difference(s: &Subject, x: &[f64], of_code: bool) -> Vec<f64> {
    let h = 1e-5;
    let n = if of_code { s.code.len() } else { x.len() };
    (0..n)
        .map(|k| {
            let (mut za, mut zb, mut xa, mut xb) =
                (s.code.clone(), s.code.clone(), x.to_vec(), x.to_vec());
            if of_code {
                za[k] += h;
                zb[k] -= h;
            } else {
                xa[k] += h;
                xb[k] -= h;
            }
            (s.reference(&za, &xa) - s.reference(&zb, &xb)) / (2.0 * h)
        })
        .collect()
}

/// Every point, every case: values against the plain network.
pub fn check_values<E: SirenEvaluator>() {
    for case in cases() {
        let s = Subject::new(&case, &device());
        let got = E::new(&s).values(&s.points);
        assert_eq!(
            got.len(),
            s.points.len(),
            "{}: one value per point",
            case.name
        );
        for (p, (g, x)) in got.iter().zip(&s.points).enumerate() {
            let want = s.reference(&s.code, x);
            assert_close(
                *g,
                want,
                1.0,
                E::TOLERANCE,
                &format!("{}: f at point {p}", case.name),
            );
        }
    }
}

/// A quantity at every 29th point against central differences of the reference.
fn check_derivative<E: SirenEvaluator>(
    what: &str,
    take: impl Fn(&mut E, &[Vec<f64>]) -> Option<Vec<Vec<f64>>>,
    want: impl Fn(&Subject, &[f64]) -> Vec<f64>,
) {
    for case in cases() {
        let s = Subject::new(&case, &device());
        let got = take(&mut E::new(&s), &s.points)
            .unwrap_or_else(|| panic!("the evaluator claims {what} but gives none"));
        assert_eq!(got.len(), s.points.len(), "{}: {what} per point", case.name);
        for (p, x) in s.points.iter().enumerate().step_by(29) {
            let want = want(&s, x);
            assert_eq!(
                got[p].len(),
                want.len(),
                "{}: {what} at point {p}",
                case.name
            );
            let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for (k, (g, w)) in got[p].iter().zip(&want).enumerate() {
                let tol = E::TOLERANCE.max(1e-6) * 20.0;
                assert_close(
                    *g,
                    *w,
                    scale,
                    tol,
                    &format!("{}: {what}[{k}] at point {p}", case.name),
                );
            }
        }
    }
}

/// `∇ₓf` against central differences.
pub fn check_gradients<E: SirenEvaluator>() {
    check_derivative::<E>("∇ₓf", |e, p| e.gradients(p), |s, x| difference(s, x, false));
}

/// `∂f/∂z` against central differences.
pub fn check_code_jacobians<E: SirenEvaluator>() {
    check_derivative::<E>(
        "∂f/∂z",
        |e, p| e.code_jacobians(p),
        |s, x| difference(s, x, true),
    );
}

/// `∇ₓ²f` against central differences of the reference's gradient by differences.
pub fn check_hessians<E: SirenEvaluator>() {
    check_derivative::<E>(
        "∇ₓ²f",
        |e, p| e.hessians(p),
        |s, x| {
            let h = 1e-4;
            let d = x.len();
            let mut out = vec![0.0; d * d];
            for i in 0..d {
                let (mut a, mut b) = (x.to_vec(), x.to_vec());
                a[i] += h;
                b[i] -= h;
                let (ga, gb) = (difference(s, &a, false), difference(s, &b, false));
                for j in 0..d {
                    out[i * d + j] = (ga[j] - gb[j]) / (2.0 * h);
                }
            }
            out
        },
    );
}

/// `siren_conformance!(module, Evaluator, [values, gradients, code_jacobians, hessians])`:
/// a test module running the named checks of the suite on `Evaluator`.
#[macro_export]
macro_rules! siren_conformance {
    ($module:ident, $evaluator:ty, [$($check:ident),+ $(,)?]) => {
        mod $module {
            #[allow(unused_imports)]
            use super::*;
            $(
                #[test]
                fn $check() {
                    $crate::siren_conformance!(@run $check, $evaluator);
                }
            )+
        }
    };
    (@run values, $e:ty) => { $crate::conformance::check_values::<$e>() };
    (@run gradients, $e:ty) => { $crate::conformance::check_gradients::<$e>() };
    (@run code_jacobians, $e:ty) => { $crate::conformance::check_code_jacobians::<$e>() };
    (@run hessians, $e:ty) => { $crate::conformance::check_hessians::<$e>() };
}

/// burn's forward pass, the one training differentiates.
pub struct BurnDecoder {
    decoder: Decoder,
    code: Vec<f64>,
}

impl SirenEvaluator for BurnDecoder {
    const TOLERANCE: f64 = 1e-5;
    fn new(s: &Subject) -> Self {
        BurnDecoder {
            decoder: s.decoder.clone(),
            code: s.code.clone(),
        }
    }
    fn values(&mut self, points: &[Vec<f64>]) -> Vec<f64> {
        let width = self.code.len() + points[0].len();
        let u: Vec<f32> = points
            .iter()
            .flat_map(|x| self.code.iter().chain(x).map(|&v| v as f32))
            .collect();
        let input = Tensor::<2>::from_data(TensorData::new(u, [points.len(), width]), &device());
        crate::values(self.decoder.forward_input(input))
            .into_iter()
            .map(f64::from)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{DecoderNet, ShapeDecoder};
    use std::sync::Arc;

    crate::siren_conformance!(burn_decoder, BurnDecoder, [values]);

    /// The batched `f32` evaluator of meshing, rendering and picking.
    struct Batched {
        shape: ShapeDecoder,
        latent: usize,
    }

    fn rows(points: &[Vec<f64>]) -> Vec<[f32; 3]> {
        points
            .iter()
            .map(|x| {
                let mut p = [0.0f32; 3];
                for (p, v) in p.iter_mut().zip(x) {
                    *p = *v as f32;
                }
                p
            })
            .collect()
    }

    impl SirenEvaluator for Batched {
        const TOLERANCE: f64 = 1e-5;
        fn new(s: &Subject) -> Self {
            let code: Vec<f32> = s.code.iter().map(|&v| v as f32).collect();
            Batched {
                shape: ShapeDecoder::new(Arc::new(DecoderNet::from_plain(&s.mlp)), &code),
                latent: s.code.len(),
            }
        }
        fn values(&mut self, points: &[Vec<f64>]) -> Vec<f64> {
            let mut out = vec![0.0; points.len()];
            self.shape.values(&rows(points), &mut out);
            out.into_iter().map(f64::from).collect()
        }
        fn gradients(&mut self, points: &[Vec<f64>]) -> Option<Vec<Vec<f64>>> {
            let n = points.len();
            let (mut v, mut g) = (vec![0.0; n], vec![[0.0; 3]; n]);
            self.shape
                .values_and_gradients(&rows(points), &mut v, &mut g);
            let d = points[0].len();
            Some(
                g.iter()
                    .map(|g| g[..d].iter().map(|&v| v as f64).collect())
                    .collect(),
            )
        }
        fn code_jacobians(&mut self, points: &[Vec<f64>]) -> Option<Vec<Vec<f64>>> {
            let n = points.len();
            let (mut v, mut j) = (vec![0.0; n], vec![0.0; n * self.latent]);
            self.shape
                .values_and_code_jacobians(&rows(points), &mut v, &mut j);
            Some(
                j.chunks(self.latent)
                    .map(|r| r.iter().map(|&v| v as f64).collect())
                    .collect(),
            )
        }
    }

    crate::siren_conformance!(shape_decoder, Batched, [values, gradients, code_jacobians]);
}
