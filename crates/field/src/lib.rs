//! Fields `f(θ, x)` on burn tensors and their differential quantities (docs/method.md, "Derivatives").
//!
//! A [`Field`] is a procedural model with its parameters ([`ProceduralField`]) or a
//! trained decoder with its latent code ([`NeuralField`]); both are written with
//! burn backend ops, so one implementation runs on plain tensors and on stacked
//! `Autodiff<Autodiff<..>>` backends. From it, [`reference::jet`] gives the value,
//! gradient `∇ₓf` and Hessian `∇ₓ²f` as tensors still differentiable in θ, and
//! [`curvature`] turns them into normals and principal curvatures.
//!
//! ```
//! use idrag_field::{ProceduralField, probe};
//! let model = idrag_shape::families::builtin("sphere").unwrap();
//! let theta = model.with_overrides(&[("radius".into(), 0.5)]).unwrap();
//! let field = ProceduralField::new(model, theta.clone());
//! let p = &probe(&field, &theta, &[vec![0.5, 0.0, 0.0]])[0];
//! assert!((p.curvatures[0] - 2.0).abs() < 1e-5 && (p.curvatures[1] - 2.0).abs() < 1e-5);
//! ```

#[cfg(test)]
mod conformance;
pub mod curvature;
pub mod dual;
mod field;
pub mod hyperjet;
mod jets;
pub mod kernel;
mod probe;
pub mod reference;
#[cfg(test)]
mod siren_suite;
pub mod tensor;

pub use field::{CodeSpread, Field, NeuralField, ProceduralField};
pub use probe::{Probe, probe, probe_by, probe_by_differences};
