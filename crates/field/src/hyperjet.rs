//! Second-order jets in `x` whose entries are [`Dual`] numbers, as a [`Real`]: the
//! fast path for procedural models. Evaluating a model's tree (written once over
//! `Real`) on jets gives `f`, `∇ₓf` and `∇ₓ²f` at a point, and each of them carries
//! its derivatives in the chosen variables (the parameters θ and, for floating
//! constraints, the point itself). So the edit energy and its gradient come out of
//! one forward evaluation per point, with no graph and no backward pass.
//!
//! For `u = φ(a)`: `u = φ(a)`, `∂ᵢu = φ'(a) ∂ᵢa`, `∂ᵢⱼu = φ''(a) ∂ᵢa ∂ⱼa + φ'(a) ∂ᵢⱼa`;
//! for `u = F(a, b)` the same with the partials of `F`. Second derivatives are kept
//! for the pairs `i ≤ j` of three coordinates (2D fields leave the `z` entries 0).
//!
//! ```
//! use idrag_field::hyperjet::Jet2;
//! use idrag_shape::Real;
//! // f = x² y at (2, 3): ∂f/∂x = 12, ∂²f/∂x∂y = 4.
//! let x = Jet2::<1>::coordinate(2.0, 0);
//! let y = Jet2::<1>::coordinate(3.0, 1);
//! let f = x.sq() * y;
//! assert_eq!((f.v.v, f.g[0].v, f.h[1].v), (12.0, 12.0, 4.0));
//! ```

use crate::dual::Dual;
use idrag_shape::Real;
use std::ops::{Add, Div, Mul, Neg, Sub};

/// The pairs `(i, j)`, `i ≤ j`, of three coordinates, in storage order.
pub const PAIRS: [(usize, usize); 6] = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)];

/// Index of the pair `(i, j)` in [`PAIRS`] (either order).
pub fn pair(i: usize, j: usize) -> usize {
    crate::kernel::pair_index(3, i, j)
}

/// A value with its first and second derivatives in `x`, each a [`Dual`] in `N`
/// other variables.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Jet2<const N: usize> {
    pub v: Dual<N>,
    pub g: [Dual<N>; 3],
    pub h: [Dual<N>; 6],
}

impl<const N: usize> Jet2<N> {
    /// A constant (no dependence on `x`).
    pub fn constant(v: Dual<N>) -> Jet2<N> {
        let z = Dual::constant(0.0);
        Jet2 {
            v,
            g: [z; 3],
            h: [z; 6],
        }
    }

    /// Coordinate `c` of the point, at value `v`.
    pub fn coordinate(v: f64, c: usize) -> Jet2<N> {
        Jet2::coordinate_dual(Dual::constant(v), c)
    }

    /// Coordinate `c` whose value is itself a dual (a point that is a variable).
    pub fn coordinate_dual(v: Dual<N>, c: usize) -> Jet2<N> {
        let mut j = Jet2::constant(v);
        j.g[c] = Dual::constant(1.0);
        j
    }

    /// `φ(self)` from `φ(a)`, `φ'(a)`, `φ''(a)` at the value.
    fn unary(self, f: Dual<N>, f1: Dual<N>, f2: Dual<N>) -> Jet2<N> {
        let g = self.g.map(|gi| f1 * gi);
        let h = std::array::from_fn(|k| {
            let (i, j) = PAIRS[k];
            f2 * self.g[i] * self.g[j] + f1 * self.h[k]
        });
        Jet2 { v: f, g, h }
    }

    /// `F(self, o)` from `F` and its partials `(F_a, F_b, F_aa, F_ab, F_bb)`.
    fn binary(self, o: Jet2<N>, f: Dual<N>, d: [Dual<N>; 5]) -> Jet2<N> {
        let [fa, fb, faa, fab, fbb] = d;
        let g = std::array::from_fn(|i| fa * self.g[i] + fb * o.g[i]);
        let h = std::array::from_fn(|k| {
            let (i, j) = PAIRS[k];
            fa * self.h[k]
                + fb * o.h[k]
                + faa * self.g[i] * self.g[j]
                + fbb * o.g[i] * o.g[j]
                + fab * (self.g[i] * o.g[j] + self.g[j] * o.g[i])
        });
        Jet2 { v: f, g, h }
    }

    fn lift(v: f64) -> Dual<N> {
        Dual::constant(v)
    }
}

impl<const N: usize> Add for Jet2<N> {
    type Output = Jet2<N>;
    fn add(self, o: Jet2<N>) -> Jet2<N> {
        Jet2 {
            v: self.v + o.v,
            g: std::array::from_fn(|i| self.g[i] + o.g[i]),
            h: std::array::from_fn(|k| self.h[k] + o.h[k]),
        }
    }
}

impl<const N: usize> Sub for Jet2<N> {
    type Output = Jet2<N>;
    fn sub(self, o: Jet2<N>) -> Jet2<N> {
        self + (-o)
    }
}

impl<const N: usize> Neg for Jet2<N> {
    type Output = Jet2<N>;
    fn neg(self) -> Jet2<N> {
        Jet2 {
            v: -self.v,
            g: self.g.map(|x| -x),
            h: self.h.map(|x| -x),
        }
    }
}

impl<const N: usize> Mul for Jet2<N> {
    type Output = Jet2<N>;
    fn mul(self, o: Jet2<N>) -> Jet2<N> {
        let one = Jet2::<N>::lift(1.0);
        let zero = Jet2::<N>::lift(0.0);
        self.binary(o, self.v * o.v, [o.v, self.v, zero, one, zero])
    }
}

impl<const N: usize> Div for Jet2<N> {
    type Output = Jet2<N>;
    fn div(self, o: Jet2<N>) -> Jet2<N> {
        // F = a / b: F_a = 1/b, F_b = −a/b², F_aa = 0, F_ab = −1/b², F_bb = 2a/b³.
        let r = Jet2::<N>::lift(1.0) / o.v;
        let q = self.v * r;
        let zero = Jet2::<N>::lift(0.0);
        self.binary(o, q, [r, -(q * r), zero, -(r * r), (q * r * r).mul_c(2.0)])
    }
}

impl<const N: usize> Real for Jet2<N> {
    fn lit(&self, v: f64) -> Jet2<N> {
        Jet2::constant(Dual::constant(v))
    }
    fn add_c(self, c: f64) -> Jet2<N> {
        Jet2 {
            v: self.v.add_c(c),
            ..self
        }
    }
    fn mul_c(self, c: f64) -> Jet2<N> {
        Jet2 {
            v: self.v.mul_c(c),
            g: self.g.map(|x| x.mul_c(c)),
            h: self.h.map(|x| x.mul_c(c)),
        }
    }
    fn sqrt(self) -> Jet2<N> {
        let r = self.v.sqrt();
        let d1 = recip(r.mul_c(2.0));
        // φ'' = −1/(4 v^{3/2}) = −φ' / (2 v)
        let d2 = -(d1 / self.v.mul_c(2.0));
        self.unary(r, d1, d2)
    }
    fn sin(self) -> Jet2<N> {
        let (s, c) = (self.v.sin(), self.v.cos());
        self.unary(s, c, -s)
    }
    fn cos(self) -> Jet2<N> {
        let (s, c) = (self.v.sin(), self.v.cos());
        self.unary(c, -s, -c)
    }
    fn exp(self) -> Jet2<N> {
        let e = self.v.exp();
        self.unary(e, e, e)
    }
    fn ln(self) -> Jet2<N> {
        let r = recip(self.v);
        self.unary(self.v.ln(), r, -(r * r))
    }
    fn abs(self) -> Jet2<N> {
        if self.v.v < 0.0 { -self } else { self }
    }
    fn floor(self) -> Jet2<N> {
        Jet2::constant(self.v.floor())
    }
    fn atan2(self, x: Jet2<N>) -> Jet2<N> {
        // F(y, x) = atan2(y, x), r² = x² + y²: F_y = x/r², F_x = −y/r²,
        // F_yy = −2xy/r⁴, F_xx = 2xy/r⁴, F_yx = (y² − x²)/r⁴.
        let (yv, xv) = (self.v, x.v);
        let r2 = yv * yv + xv * xv;
        let r4 = r2 * r2;
        let xy = xv * yv;
        self.binary(
            x,
            yv.atan2(xv),
            [
                xv / r2,
                -(yv / r2),
                -(xy.mul_c(2.0) / r4),
                (yv * yv - xv * xv) / r4,
                xy.mul_c(2.0) / r4,
            ],
        )
    }
    fn max(self, o: Jet2<N>) -> Jet2<N> {
        if self.v.v >= o.v.v { self } else { o }
    }
    fn min(self, o: Jet2<N>) -> Jet2<N> {
        if self.v.v <= o.v.v { self } else { o }
    }
    fn clamp(self, lo: f64, hi: f64) -> Jet2<N> {
        if self.v.v < lo {
            self.lit(lo)
        } else if self.v.v > hi {
            self.lit(hi)
        } else {
            self
        }
    }
    fn step(self) -> Jet2<N> {
        self.lit(if self.v.v >= 0.0 { 1.0 } else { 0.0 })
    }
    fn step_strict(self) -> Jet2<N> {
        self.lit(if self.v.v > 0.0 { 1.0 } else { 0.0 })
    }
}

/// `1 / d`.
fn recip<const N: usize>(d: Dual<N>) -> Dual<N> {
    Dual::constant(1.0) / d
}

#[cfg(test)]
mod tests {
    use super::*;
    use idrag_shape::families::builtin;

    /// On a procedural model, the jet's value, gradient and Hessian match central
    /// differences of the plain f64 evaluation, and their θ-derivatives match
    /// differences in θ.
    #[test]
    fn jets_of_a_model_match_finite_differences() {
        for name in ["flower", "cup", "emoji", "snowman", "table"] {
            let m = builtin(name).unwrap();
            let theta = m.defaults();
            let x0 = [0.21, 0.13, -0.07];
            let d = m.dim as usize;
            let th: Vec<Jet2<24>> = theta
                .iter()
                .enumerate()
                .map(|(k, &t)| Jet2::constant(Dual::variable(t, k.min(23))))
                .collect();
            let xs: [Jet2<24>; 3] = std::array::from_fn(|c| match c < d {
                true => Jet2::coordinate(x0[c], c),
                false => Jet2::constant(Dual::constant(0.0)),
            });
            let j = m.eval(&th, &xs);
            let f = |t: &[f64], x: &[f64]| m.eval_f64(t, &x[..d]);
            let x: Vec<f64> = x0[..d].to_vec();
            let h = 1e-5;
            let scale = 1.0 + j.g.iter().map(|g| g.v.abs()).fold(0.0, f64::max);
            assert!((j.v.v - f(&theta, &x)).abs() < 1e-12, "{name} value");
            for c in 0..d {
                let mut a = x.clone();
                let mut b = x.clone();
                a[c] += h;
                b[c] -= h;
                let fd = (f(&theta, &a) - f(&theta, &b)) / (2.0 * h);
                assert!(
                    (j.g[c].v - fd).abs() < 1e-5 * scale,
                    "{name} ∂{c}: {} vs {fd}",
                    j.g[c].v
                );
                for e in 0..d {
                    // ∂_e of the analytic gradient component c, by differences of the jet.
                    let g_at = |y: &[f64]| {
                        let xs: [Jet2<1>; 3] = std::array::from_fn(|k| match k < d {
                            true => Jet2::coordinate(y[k], k),
                            false => Jet2::constant(Dual::constant(0.0)),
                        });
                        let th: Vec<Jet2<1>> = theta
                            .iter()
                            .map(|&t| Jet2::constant(Dual::constant(t)))
                            .collect();
                        m.eval(&th, &xs).g[c].v
                    };
                    let mut a = x.clone();
                    let mut b = x.clone();
                    a[e] += h;
                    b[e] -= h;
                    let fd = (g_at(&a) - g_at(&b)) / (2.0 * h);
                    let got = j.h[pair(c, e)].v;
                    assert!(
                        (got - fd).abs() < 1e-4 * (1.0 + fd.abs()),
                        "{name} ∂{c}∂{e}: {got} vs {fd}"
                    );
                }
            }
            for k in 0..theta.len().min(23) {
                let mut a = theta.clone();
                let mut b = theta.clone();
                a[k] += h;
                b[k] -= h;
                let fd = (f(&a, &x) - f(&b, &x)) / (2.0 * h);
                assert!(
                    (j.v.d[k] - fd).abs() < 1e-5 * scale,
                    "{name} ∂f/∂θ{k}: {} vs {fd}",
                    j.v.d[k]
                );
            }
        }
    }
}
