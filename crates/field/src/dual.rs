//! Forward-mode dual numbers with up to [`MAX_DUAL`] derivative components, as a
//! [`Real`]: the curvature formulas and edit energies, written once over `Real`,
//! give their value and their gradient in the jet `(f, ∇f, ∇²f)` of one point,
//! which is what the hand-written kernel's reverse pass ([`crate::kernel`]) needs.
//!
//! `(v, d) ∘ (w, e)`: `+` gives `(v + w, d + e)`, `·` gives `(v w, v e + w d)`, and
//! so on by the chain rule; a function with a kink (max, abs, clamp) takes the
//! derivative of the branch its value is on.
//!
//! ```
//! use idrag_field::dual::Dual;
//! use idrag_shape::Real;
//! let x = Dual::<2>::variable(3.0, 0);
//! let y = Dual::<2>::variable(2.0, 1);
//! let f = (x.clone() * y.clone()).sin() + x.sq();
//! assert!((f.d[0] - (2.0 * 6f64.cos() + 6.0)).abs() < 1e-12); // ∂f/∂x = y cos(xy) + 2x
//! assert!((f.d[1] - 3.0 * 6f64.cos()).abs() < 1e-12); // ∂f/∂y = x cos(xy)
//! ```

use idrag_shape::Real;
use std::ops::{Add, Div, Mul, Neg, Sub};

/// Derivative components a [`Dual`] carries: `1 + 3 + 6` for a 3D jet.
pub const MAX_DUAL: usize = 10;

/// A value and its derivatives in `N` variables (default [`MAX_DUAL`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dual<const N: usize = MAX_DUAL> {
    pub v: f64,
    pub d: [f64; N],
}

impl<const N: usize> Dual<N> {
    /// A constant.
    pub fn constant(v: f64) -> Dual<N> {
        Dual { v, d: [0.0; N] }
    }
    /// Variable number `k` (`∂/∂k = 1`).
    pub fn variable(v: f64, k: usize) -> Dual<N> {
        let mut d = [0.0; N];
        d[k] = 1.0;
        Dual { v, d }
    }
    /// `(f(v), f'(v) d)`.
    fn chain(self, v: f64, dv: f64) -> Dual<N> {
        Dual {
            v,
            d: self.d.map(|x| x * dv),
        }
    }
    fn zip(a: [f64; N], b: [f64; N], f: impl Fn(f64, f64) -> f64) -> [f64; N] {
        std::array::from_fn(|k| f(a[k], b[k]))
    }
}

impl<const N: usize> Add for Dual<N> {
    type Output = Dual<N>;
    fn add(self, o: Dual<N>) -> Dual<N> {
        Dual {
            v: self.v + o.v,
            d: Dual::<N>::zip(self.d, o.d, |a, b| a + b),
        }
    }
}

impl<const N: usize> Sub for Dual<N> {
    type Output = Dual<N>;
    fn sub(self, o: Dual<N>) -> Dual<N> {
        Dual {
            v: self.v - o.v,
            d: Dual::<N>::zip(self.d, o.d, |a, b| a - b),
        }
    }
}

// The product and quotient rules are what these impls are for.
#[allow(clippy::suspicious_arithmetic_impl)]
impl<const N: usize> Mul for Dual<N> {
    type Output = Dual<N>;
    fn mul(self, o: Dual<N>) -> Dual<N> {
        Dual {
            v: self.v * o.v,
            d: Dual::<N>::zip(self.d, o.d, |a, b| a * o.v + self.v * b),
        }
    }
}

#[allow(clippy::suspicious_arithmetic_impl)]
impl<const N: usize> Div for Dual<N> {
    type Output = Dual<N>;
    fn div(self, o: Dual<N>) -> Dual<N> {
        let q = self.v / o.v;
        Dual {
            v: q,
            d: Dual::<N>::zip(self.d, o.d, |a, b| (a - q * b) / o.v),
        }
    }
}

impl<const N: usize> Neg for Dual<N> {
    type Output = Dual<N>;
    fn neg(self) -> Dual<N> {
        Dual {
            v: -self.v,
            d: self.d.map(|x| -x),
        }
    }
}

impl<const N: usize> Real for Dual<N> {
    fn lit(&self, v: f64) -> Dual<N> {
        Dual::<N>::constant(v)
    }
    fn add_c(self, c: f64) -> Dual<N> {
        Dual {
            v: self.v + c,
            d: self.d,
        }
    }
    fn mul_c(self, c: f64) -> Dual<N> {
        self.chain(self.v * c, c)
    }
    fn sqrt(self) -> Dual<N> {
        let r = self.v.sqrt();
        self.chain(r, 0.5 / r)
    }
    fn sin(self) -> Dual<N> {
        self.chain(self.v.sin(), self.v.cos())
    }
    fn cos(self) -> Dual<N> {
        self.chain(self.v.cos(), -self.v.sin())
    }
    fn exp(self) -> Dual<N> {
        let e = self.v.exp();
        self.chain(e, e)
    }
    fn ln(self) -> Dual<N> {
        self.chain(self.v.ln(), 1.0 / self.v)
    }
    fn abs(self) -> Dual<N> {
        self.chain(self.v.abs(), if self.v < 0.0 { -1.0 } else { 1.0 })
    }
    fn floor(self) -> Dual<N> {
        Dual::<N>::constant(self.v.floor())
    }
    fn atan2(self, x: Dual<N>) -> Dual<N> {
        // d atan2(y, x) = (x dy − y dx) / (x² + y²)
        let r2 = self.v * self.v + x.v * x.v;
        Dual {
            v: self.v.atan2(x.v),
            d: Dual::<N>::zip(self.d, x.d, |dy, dx| (x.v * dy - self.v * dx) / r2),
        }
    }
    fn max(self, o: Dual<N>) -> Dual<N> {
        if self.v >= o.v { self } else { o }
    }
    fn min(self, o: Dual<N>) -> Dual<N> {
        if self.v <= o.v { self } else { o }
    }
    fn clamp(self, lo: f64, hi: f64) -> Dual<N> {
        if self.v < lo {
            Dual::<N>::constant(lo)
        } else if self.v > hi {
            Dual::<N>::constant(hi)
        } else {
            self
        }
    }
    fn step(self) -> Dual<N> {
        Dual::<N>::constant(if self.v >= 0.0 { 1.0 } else { 0.0 })
    }
    fn step_strict(self) -> Dual<N> {
        Dual::<N>::constant(if self.v > 0.0 { 1.0 } else { 0.0 })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::curvature::curvatures_3d;

    /// Every operation against a central difference.
    #[test]
    fn derivatives_match_finite_differences() {
        let f = |a: Dual, b: Dual| -> Dual {
            let t = (a.sq() + b.sq()).sqrt() / (a - b.mul_c(0.3)).exp();
            t.ln().abs() + b.atan2(a) + a.cos() * b.sin()
                - t.max(a).min(b.add_c(2.0)).clamp(-5.0, 5.0)
        };
        let (a0, b0) = (0.7, -0.4);
        let d = f(Dual::variable(a0, 0), Dual::variable(b0, 1));
        let h = 1e-6;
        let fd = |da: f64, db: f64| {
            (f(Dual::constant(a0 + da), Dual::constant(b0 + db)).v
                - f(Dual::constant(a0 - da), Dual::constant(b0 - db)).v)
                / (2.0 * h)
        };
        assert!(
            (d.d[0] - fd(h, 0.0)).abs() < 1e-6,
            "{} {}",
            d.d[0],
            fd(h, 0.0)
        );
        assert!(
            (d.d[1] - fd(0.0, h)).abs() < 1e-6,
            "{} {}",
            d.d[1],
            fd(0.0, h)
        );
    }

    /// Curvatures of a generic jet, differentiated in all 12 inputs by duals
    /// (in two groups of 6), against central differences.
    #[test]
    fn curvature_gradient_matches_finite_differences() {
        let g0 = [0.3, -0.8, 0.5];
        let h0 = [1.2, 0.3, -0.4, 0.3, 0.6, 0.2, -0.4, 0.2, -0.9];
        let inputs: Vec<f64> = g0.iter().chain(h0.iter()).copied().collect();
        for group in [0..6, 6..12] {
            let duals: Vec<Dual> = inputs
                .iter()
                .enumerate()
                .map(|(i, &v)| match group.contains(&i) {
                    true => Dual::variable(v, i - group.start),
                    false => Dual::constant(v),
                })
                .collect();
            let (k1, _) = curvatures_3d(&duals[..3], &duals[3..]);
            for i in group.clone() {
                let at = |s: f64| {
                    let mut p = inputs.clone();
                    p[i] += s;
                    curvatures_3d(&p[..3], &p[3..]).0
                };
                let fd = (at(1e-6) - at(-1e-6)) / 2e-6;
                assert!(
                    (k1.d[i - group.start] - fd).abs() < 1e-6,
                    "input {i}: {} vs {fd}",
                    k1.d[i - group.start]
                );
            }
        }
    }
}
