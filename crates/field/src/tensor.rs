//! Shape trees on burn tensors: [`TensorBatch`] wraps a float tensor primitive of any
//! backend `B` and implements [`Real`], so a procedural tree evaluated on `TensorBatch<B>`
//! is one burn graph. With `B = Autodiff<..>` (stacked as deep as needed) that
//! graph gives `∇ₓf`, `∇ₓ²f` and `∂/∂θ` of anything built from them (docs/method.md, "Derivatives").
//!
//! Points are batches: each coordinate a tensor of shape `[N]`; parameters and
//! constants have shape `[1]` and broadcast.

use burn_backend::{
    Backend, BoolStore, FloatDType, Scalar, Shape, TensorData, TensorMetadata, tensor::FloatTensor,
};
use idrag_shape::Real;
use std::ops::{Add, Div, Mul, Neg, Sub};

/// A batch of reals on backend `B`.
pub struct TensorBatch<B: Backend>(pub FloatTensor<B>);

impl<B: Backend> Clone for TensorBatch<B> {
    fn clone(&self) -> Self {
        TensorBatch(self.0.clone())
    }
}

impl<B: Backend> TensorBatch<B> {
    /// A tensor from values, in the given precision.
    pub fn from_f64(values: &[f64], device: &B::Device, dtype: FloatDType) -> TensorBatch<B> {
        let data = TensorData::new(values.to_vec(), [values.len()]).convert_dtype(dtype.into());
        TensorBatch(B::float_from_data(data, device))
    }

    /// The values, as f64.
    pub fn to_f64(&self) -> Vec<f64> {
        let data = burn_backend::try_read_sync(B::float_into_data(self.0.clone()))
            .expect("CPU backends read synchronously")
            .expect("reading a tensor");
        data.iter::<f64>().collect()
    }

    fn dtype(&self) -> FloatDType {
        FloatDType::from(self.0.dtype())
    }
}

macro_rules! bin {
    ($tr:ident, $f:ident, $op:ident) => {
        impl<B: Backend> $tr for TensorBatch<B> {
            type Output = TensorBatch<B>;
            fn $f(self, o: TensorBatch<B>) -> TensorBatch<B> {
                TensorBatch(B::$op(self.0, o.0))
            }
        }
    };
}
bin!(Add, add, float_add);
bin!(Sub, sub, float_sub);
bin!(Mul, mul, float_mul);
bin!(Div, div, float_div);

impl<B: Backend> Neg for TensorBatch<B> {
    type Output = TensorBatch<B>;
    fn neg(self) -> TensorBatch<B> {
        TensorBatch(B::float_neg(self.0))
    }
}

impl<B: Backend> Real for TensorBatch<B> {
    fn lit(&self, v: f64) -> Self {
        TensorBatch(B::float_full(
            Shape::new([1]),
            Scalar::Float(v),
            &self.0.device(),
            self.dtype(),
        ))
    }
    fn add_c(self, c: f64) -> Self {
        TensorBatch(B::float_add_scalar(self.0, Scalar::Float(c)))
    }
    fn mul_c(self, c: f64) -> Self {
        TensorBatch(B::float_mul_scalar(self.0, Scalar::Float(c)))
    }
    fn sqrt(self) -> Self {
        TensorBatch(B::float_sqrt(self.0))
    }
    fn sin(self) -> Self {
        TensorBatch(B::float_sin(self.0))
    }
    fn cos(self) -> Self {
        TensorBatch(B::float_cos(self.0))
    }
    fn exp(self) -> Self {
        TensorBatch(B::float_exp(self.0))
    }
    fn ln(self) -> Self {
        TensorBatch(B::float_log(self.0))
    }
    fn abs(self) -> Self {
        TensorBatch(B::float_abs(self.0))
    }
    fn floor(self) -> Self {
        TensorBatch(B::float_floor(self.0))
    }
    fn atan2(self, x: Self) -> Self {
        TensorBatch(B::float_atan2(self.0, x.0))
    }
    /// `½ (a + b + |a − b|)`: broadcasts like the arithmetic ops on every backend.
    fn max(self, o: Self) -> Self {
        let d = (self.clone() - o.clone()).abs();
        (self + o + d).mul_c(0.5)
    }
    fn min(self, o: Self) -> Self {
        let d = (self.clone() - o.clone()).abs();
        (self + o - d).mul_c(0.5)
    }
    fn clamp(self, lo: f64, hi: f64) -> Self {
        TensorBatch(B::float_clamp(self.0, Scalar::Float(lo), Scalar::Float(hi)))
    }
    fn step(self) -> Self {
        let dtype = self.dtype();
        let m = B::float_greater_equal_elem(self.0, Scalar::Float(0.0), BoolStore::Native);
        TensorBatch(B::bool_into_float(m, dtype))
    }
    fn step_strict(self) -> Self {
        let dtype = self.dtype();
        let m = B::float_greater_elem(self.0, Scalar::Float(0.0), BoolStore::Native);
        TensorBatch(B::bool_into_float(m, dtype))
    }
}

/// A constant `[rows, cols]` matrix on the device and in the precision of `like`.
pub(crate) fn constant<B: Backend>(
    values: &[f64],
    shape: [usize; 2],
    like: &FloatTensor<B>,
) -> FloatTensor<B> {
    let t = TensorBatch::<B>::from_f64(values, &like.device(), FloatDType::from(like.dtype())).0;
    B::float_reshape(t, Shape::new(shape))
}
