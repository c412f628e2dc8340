//! Fields `f(θ, x)` on burn tensors and their differential quantities.
//!
//! This crate will hold the `Field` abstraction over procedural, mesh and
//! decoder fields (SPEC §2). Its first piece is [`tensor::T`]: procedural shape
//! trees evaluated as burn tensor expressions, on any backend, including stacked
//! `Autodiff<Autodiff<..>>` backends for second derivatives.
//!
//! ```
//! use burn_autodiff::Autodiff;
//! use burn_backend::{AutodiffBackend, Backend, FloatDType, ops::FloatTensorOps};
//! use burn_flex::Flex;
//! use idrag_field::tensor::T;
//! type B = Autodiff<Flex>;
//! let model = idrag_shape::families::builtin("sphere").unwrap();
//! let dev = Default::default();
//! let theta: Vec<T<B>> = [0.5, 0.0, 0.0, 0.0].iter().map(|&v| T::from_f64(&[v], &dev, FloatDType::F64)).collect();
//! let x = T::<B>(B::float_set_require_grad(T::<B>::from_f64(&[0.3], &dev, FloatDType::F64).0, true));
//! let (y, z) = (T::from_f64(&[0.4], &dev, FloatDType::F64), T::from_f64(&[0.0], &dev, FloatDType::F64));
//! let f = model.eval(&theta, &[x.clone(), y, z]);
//! let grads = B::backward(B::float_sum(f.0));
//! let gx = T::<Flex>(B::grad(&x.0, &grads).unwrap()).to_f64();
//! assert!((gx[0] - 0.6).abs() < 1e-9); // ∂/∂x |p| = x / |p| = 0.3 / 0.5
//! ```

pub mod tensor;
