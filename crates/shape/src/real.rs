//! The number type a shape tree is evaluated with.
//!
//! A tree is written once and evaluated with any [`Real`]: plain `f32`/`f64` for
//! sampling, meshing and rendering (millions of points), and batched burn tensors
//! (in `idrag-field`) where every operation is recorded by autodiff, at any depth
//! of stacked `Autodiff<Autodiff<..>>` backends. That is why the trait is small
//! and made only of operations that every burn backend differentiates.

use std::ops::{Add, Div, Mul, Neg, Sub};

/// A real number, or a batch of them, as a shape tree sees it.
pub trait Real:
    Clone
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// A constant that combines with `self` (same device, broadcastable shape).
    fn lit(&self, v: f64) -> Self;
    /// `self + c`.
    fn add_c(self, c: f64) -> Self;
    /// `self * c`.
    fn mul_c(self, c: f64) -> Self;
    fn sqrt(self) -> Self;
    fn sin(self) -> Self;
    fn cos(self) -> Self;
    fn exp(self) -> Self;
    fn ln(self) -> Self;
    fn abs(self) -> Self;
    fn floor(self) -> Self;
    /// `atan2(self, x)`, the angle of `(x, self)`.
    fn atan2(self, x: Self) -> Self;
    fn max(self, o: Self) -> Self;
    fn min(self, o: Self) -> Self;
    fn clamp(self, lo: f64, hi: f64) -> Self;
    /// 1 where `self ≥ 0`, else 0 (derivative 0).
    fn step(self) -> Self;
    /// 1 where `self > 0`, else 0 (derivative 0).
    fn step_strict(self) -> Self;

    /// `self²`.
    fn sq(self) -> Self {
        self.clone() * self
    }
    /// `max(self, 0)`.
    fn relu(self) -> Self {
        let z = self.lit(0.0);
        self.max(z)
    }
}

macro_rules! impl_real_float {
    ($t:ty) => {
        impl Real for $t {
            #[inline]
            fn lit(&self, v: f64) -> Self {
                v as $t
            }
            #[inline]
            fn add_c(self, c: f64) -> Self {
                self + c as $t
            }
            #[inline]
            fn mul_c(self, c: f64) -> Self {
                self * c as $t
            }
            #[inline]
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            #[inline]
            fn sin(self) -> Self {
                <$t>::sin(self)
            }
            #[inline]
            fn cos(self) -> Self {
                <$t>::cos(self)
            }
            #[inline]
            fn exp(self) -> Self {
                <$t>::exp(self)
            }
            #[inline]
            fn ln(self) -> Self {
                <$t>::ln(self)
            }
            #[inline]
            fn abs(self) -> Self {
                <$t>::abs(self)
            }
            #[inline]
            fn floor(self) -> Self {
                <$t>::floor(self)
            }
            #[inline]
            fn atan2(self, x: Self) -> Self {
                <$t>::atan2(self, x)
            }
            #[inline]
            fn max(self, o: Self) -> Self {
                <$t>::max(self, o)
            }
            #[inline]
            fn min(self, o: Self) -> Self {
                <$t>::min(self, o)
            }
            #[inline]
            fn clamp(self, lo: f64, hi: f64) -> Self {
                <$t>::clamp(self, lo as $t, hi as $t)
            }
            #[inline]
            fn step(self) -> Self {
                if self >= 0.0 { 1.0 } else { 0.0 }
            }
            #[inline]
            fn step_strict(self) -> Self {
                if self > 0.0 { 1.0 } else { 0.0 }
            }
        }
    };
}

impl_real_float!(f32);
impl_real_float!(f64);
