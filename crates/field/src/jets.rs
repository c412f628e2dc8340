//! The fast path for SIREN decoders: forward-mode jets (docs/method.md, "Derivatives"). Each layer
//! carries the value, the `D` first derivatives in `x` and the `D(D+1)/2` second
//! derivatives as one stacked matrix, so every linear layer is one matmul:
//! `a = W u + b`, `da = W du`, `d²a = W d²u`; `h = sin a`, `dh = cos a · da`,
//! `d²h = −sin a · da daᵀ + cos a · d²a`. The result is built from ordinary tensor
//! ops, so one autodiff level gives `∂/∂θ` and `∂/∂x` of anything computed from it.

use crate::NeuralField;
use crate::kernel::{pair_index, pairs};
use crate::reference::Jet;
use crate::tensor::constant;
use burn_backend::{Backend, Shape, Slice, tensor::FloatTensor};

fn rows<B: Backend>(t: FloatTensor<B>, k: usize, n: usize) -> FloatTensor<B> {
    B::float_slice(
        t,
        &[
            Slice {
                start: (k * n) as isize,
                end: Some(((k + 1) * n) as isize),
                step: 1,
            },
            Slice {
                start: 0,
                end: None,
                step: 1,
            },
        ],
    )
}

/// A layer's jet: value `[N, H]`, first derivatives, second derivatives (`c ≤ d`).
/// `None` stands for a block that is identically zero.
struct Blocks<B: Backend> {
    value: FloatTensor<B>,
    d1: Vec<Option<FloatTensor<B>>>,
    d2: Vec<Option<FloatTensor<B>>>,
}

fn mul<B: Backend>(a: FloatTensor<B>, b: FloatTensor<B>) -> FloatTensor<B> {
    B::float_mul(a, b)
}

/// `h = sin(a)` on a jet.
fn sine<B: Backend>(a: Blocks<B>, d: usize) -> Blocks<B> {
    let s = B::float_sin(a.value.clone());
    let c = B::float_cos(a.value);
    let d1: Vec<Option<FloatTensor<B>>> =
        a.d1.iter()
            .map(|x| x.clone().map(|x| mul::<B>(c.clone(), x)))
            .collect();
    let d2 = pairs(d)
        .into_iter()
        .zip(a.d2)
        .map(|((i, j), dd)| {
            let first = match (&a.d1[i], &a.d1[j]) {
                (Some(x), Some(y)) => Some(B::float_neg(mul::<B>(
                    mul::<B>(s.clone(), x.clone()),
                    y.clone(),
                ))),
                _ => None,
            };
            let second = dd.map(|dd| mul::<B>(c.clone(), dd));
            match (first, second) {
                (Some(x), Some(y)) => Some(B::float_add(x, y)),
                (x, y) => x.or(y),
            }
        })
        .collect();
    Blocks { value: s, d1, d2 }
}

/// `u W + b` on a jet, with the non-zero blocks stacked into one matmul.
fn linear<B: Backend>(u: Blocks<B>, w: FloatTensor<B>, b: FloatTensor<B>, n: usize) -> Blocks<B> {
    let mut stack = vec![u.value];
    let mut slots_d1 = Vec::new();
    let mut slots_d2 = Vec::new();
    for x in u.d1 {
        slots_d1.push(x.map(|x| {
            stack.push(x);
            stack.len() - 1
        }));
    }
    for x in u.d2 {
        slots_d2.push(x.map(|x| {
            stack.push(x);
            stack.len() - 1
        }));
    }
    let all = B::float_matmul(B::float_cat(stack, 0), w);
    let value = B::float_add(rows::<B>(all.clone(), 0, n), b);
    let take = |s: Option<usize>| s.map(|k| rows::<B>(all.clone(), k, n));
    Blocks {
        value,
        d1: slots_d1.into_iter().map(take).collect(),
        d2: slots_d2.into_iter().map(take).collect(),
    }
}

impl NeuralField {
    /// `f`, `∇ₓf`, `∇ₓ²f` at points `xs` (`dim` tensors `[N]`) with the code `theta[0]`.
    pub fn jet<B: Backend>(&self, theta: &[FloatTensor<B>], xs: &[FloatTensor<B>]) -> Jet<B> {
        let (n, z, x, ones) = self.inputs::<B>(theta, xs);
        let (lat, d) = (self.mlp.latent, self.mlp.dim);
        let like = &xs[0];
        let npairs = d * (d + 1) / 2;
        // The input u = [z, x] as a jet (for DeepSDF's re-injection).
        let input = || -> Blocks<B> {
            let value = B::float_cat(vec![B::float_matmul(ones.clone(), z.clone()), x.clone()], 1);
            let d1 = (0..d)
                .map(|c| {
                    let mut e = vec![0.0; lat + d];
                    e[lat + c] = 1.0;
                    Some(B::float_matmul(
                        ones.clone(),
                        constant::<B>(&e, [1, lat + d], like),
                    ))
                })
                .collect();
            Blocks {
                value,
                d1,
                d2: (0..npairs).map(|_| None).collect(),
            }
        };
        let mut h: Option<Blocks<B>> = None;
        for (i, l) in self.net().layers.iter().enumerate() {
            let (wt, fan_in, fan_out) = (&l.w, &l.fan_in, &l.fan_out);
            let b = constant::<B>(&l.b, [1, *fan_out], like);
            let a = if i == 0 {
                // a = x W_x + z W_z + b; ∂a/∂x_c is row c of W_x for every point.
                let wz = constant::<B>(&wt[..lat * fan_out], [lat, *fan_out], like);
                let wx = constant::<B>(&wt[lat * fan_out..], [d, *fan_out], like);
                let value = B::float_add(
                    B::float_add(
                        B::float_matmul(x.clone(), wx),
                        B::float_matmul(z.clone(), wz),
                    ),
                    b,
                );
                let d1 = (0..d)
                    .map(|c| {
                        let row = constant::<B>(
                            &wt[(lat + c) * fan_out..(lat + c + 1) * fan_out],
                            [1, *fan_out],
                            like,
                        );
                        Some(B::float_matmul(ones.clone(), row))
                    })
                    .collect();
                Blocks {
                    value,
                    d1,
                    d2: (0..npairs).map(|_| None).collect(),
                }
            } else {
                let mut u = h.take().expect("a previous layer");
                if self.mlp.latent_in == Some(i) {
                    let v = input();
                    let zeros = |w: usize| constant::<B>(&vec![0.0; n * w], [n, w], like);
                    let cat = |a: Option<FloatTensor<B>>,
                               b: Option<FloatTensor<B>>,
                               wa: usize,
                               wb: usize| match (a, b) {
                        (None, None) => None,
                        (a, b) => Some(B::float_cat(
                            vec![
                                a.unwrap_or_else(|| zeros(wa)),
                                b.unwrap_or_else(|| zeros(wb)),
                            ],
                            1,
                        )),
                    };
                    let wa = fan_in - (lat + d);
                    u = Blocks {
                        value: B::float_cat(vec![u.value, v.value], 1),
                        d1: u
                            .d1
                            .into_iter()
                            .zip(v.d1)
                            .map(|(a, b)| cat(a, b, wa, lat + d))
                            .collect(),
                        d2: u
                            .d2
                            .into_iter()
                            .zip(v.d2)
                            .map(|(a, b)| cat(a, b, wa, lat + d))
                            .collect(),
                    };
                }
                let w = constant::<B>(wt, [*fan_in, *fan_out], like);
                linear(u, w, b, n)
            };
            h = Some(if l.sine { sine(a, d) } else { a });
        }
        let out = h.expect("at least one layer");
        let flat = |t: Option<FloatTensor<B>>| match t {
            Some(t) => B::float_reshape(t, Shape::new([n])),
            None => B::float_mul_scalar(xs[0].clone(), burn_backend::Scalar::Float(0.0)),
        };
        let grad: Vec<FloatTensor<B>> = out.d1.into_iter().map(flat).collect();
        let d2: Vec<FloatTensor<B>> = out.d2.into_iter().map(flat).collect();
        let hess = (0..d * d)
            .map(|k| d2[pair_index(d, k / d, k % d)].clone())
            .collect();
        Jet {
            value: B::float_reshape(out.value, Shape::new([n])),
            grad,
            hess,
        }
    }
}
