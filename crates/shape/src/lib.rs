//! Procedural implicit models as data.
//!
//! A [`Model`] is a tree of primitives and operators over signed distance
//! fields ([`Shape`]) whose numbers are expressions over named, bounded
//! parameters θ: the parametric field `f(θ, x)` of the paper (docs/method.md, "Fields"), negative
//! inside. One tree, many evaluators: it is generic over [`Real`], so the same
//! model runs on plain `f32` for sampling and meshing, and on burn tensors
//! (crate `idrag-field`) for gradients, Hessians and `∂/∂θ` through autodiff.
//!
//! Models come from the builder API, from a JSON model file
//! ([`Model::from_json`], schema in docs/model-files.md), or from the built-in
//! [`families`] (`table`, `vase`, `glyph`, the primitives).
//!
//! ```
//! use idrag_shape::{builder::*, p, Model, Param};
//! let m = Model::new(
//!     "ball",
//!     "a sphere",
//!     vec![Param::new("r", 0.5, 0.1, 0.9, "radius")],
//!     sphere(p("r")),
//! )
//! .unwrap();
//! let d = m.eval_f64(&m.defaults(), &[1.0, 0.0, 0.0]);
//! assert!((d - 0.5).abs() < 1e-6);
//! ```

pub mod bound;
pub mod builder;
pub mod expr;
pub mod families;
pub mod model;
pub mod node;
pub mod real;
mod values;

pub use bound::Region;
pub use expr::{Scalar, p};
pub use model::{Model, Param};
pub use node::{Axis, P3, Shape};
pub use real::Real;
pub use values::ProceduralSdf;

/// What can go wrong when building, reading or evaluating a model.
#[derive(Debug, thiserror::Error)]
pub enum ShapeError {
    #[error("unknown parameter `{0}`")]
    UnknownParameter(String),
    #[error("unknown model `{name}`; built-in models: {known}")]
    UnknownModel { name: String, known: String },
    #[error("parameter `{name}` = {value} is outside its range [{min}, {max}]")]
    OutOfRange {
        name: String,
        value: f64,
        min: f64,
        max: f64,
    },
    #[error("invalid expression `{expr}` at column {column}: {message}")]
    Expression {
        expr: String,
        column: usize,
        message: String,
    },
    #[error("malformed model file at line {line}, column {column}: {message}")]
    Json {
        line: usize,
        column: usize,
        message: String,
    },
    #[error("invalid model: {0}")]
    Invalid(String),
}
