//! Drag editing (docs/method.md, "Energies"): constraints on a field's surface, the energy that
//! measures them, and the solver that moves θ (a latent code or procedural
//! parameters) until a dragged point lands on its target while local orientation
//! and curvature are kept.
//!
//! ```
//! use idrag_drag::{EditSpec, SolveOptions, solve};
//! use idrag_field::ProceduralField;
//! let model = idrag_shape::families::builtin("circle").unwrap();
//! let theta = model.with_overrides(&[("radius".into(), 0.3)]).unwrap();
//! let field = ProceduralField::new(model, theta);
//! // Drag the rightmost point of the circle outward by 0.1, centre frozen.
//! let spec = EditSpec::from_json(r#"{
//!   "constraints": [{"kind": "drag", "source": [0.3, 0.0], "target": [0.4, 0.0]}],
//!   "solver": {"iterations": 400},
//!   "freeze": ["cx", "cy"]
//! }"#).unwrap();
//! let edit = solve(&field, &spec, SolveOptions::default()).unwrap();
//! assert!((edit.theta[0] - 0.4).abs() < 1e-3);
//! ```

mod adam;
#[cfg(any(test, feature = "conformance"))]
pub mod conformance;
mod constraint;
mod energy;
mod kernel_path;
mod lm;
mod path;
mod prior;
mod procedural_path;
mod report;
mod solver;
mod spec;
mod surface_metric;

pub use constraint::{Constraint, Kind, NEAR_SURFACE, ON_SURFACE, Terms, resolve};
pub use energy::{Evaluation, Residuals, TermValues, evaluate, residuals};
pub use kernel_path::KernelPath;
pub use path::{At, BurnPath, EditField, EnergyPath};
pub use procedural_path::ProceduralPath;
pub use solver::{
    ConstraintReport, EditResult, Method, Problem, Report, SolveOptions, Solver, Status,
    StopReason, check, solve, solve_constraints,
};
pub use spec::{
    ADAM_ITERATIONS, Alpha, AlphaRule, CODES_RIDGE, CONTINUATION_LENGTH, ConstraintSpec,
    Continuation, CurvatureSpec, DerivativePath, EditSpec, LM_ITERATIONS, LatentPriorSpec,
    LatentScale, Optimizer, Precision, PriorCentre, SURFACE_RADIUS, SolverSpec, Start, StepMetric,
    TermsSpec, TiltSpec,
};
pub use surface_metric::SurfaceMotion;

/// Errors of an edit; each names the place in the edit file (or in the new targets
/// of a live drag).
#[derive(Debug, thiserror::Error)]
pub enum DragError {
    /// The edit file is not JSON of the edit-file format.
    #[error("edit file, {at}: {message}")]
    Spec { at: String, message: String },
    /// A constraint's points, weights or terms are wrong for this model.
    #[error("edit file, `{at}` {message}")]
    Constraint { at: String, message: String },
    /// A constraint's point is where the field has no second derivatives.
    #[error(
        "edit file, `{at}` the field's derivatives are not finite at {point:?} (the surface is not twice differentiable there: a sharp edge or a symmetry axis); move the point"
    )]
    NotTwiceDifferentiable { at: String, point: Vec<f64> },
    /// A solver setting (`solver.…`) is out of its range or wrong for this model.
    #[error("edit file, `{at}` {message}")]
    Solver { at: String, message: String },
    /// `freeze` names an unknown parameter, or every parameter.
    #[error("edit file, `freeze` {message}")]
    Freeze { message: String },
    /// The latent prior's weight, or a model without training codes.
    #[error("edit file, `latent_prior` {message}")]
    LatentPrior { message: String },
    /// New drag targets of a live solve that do not fit its constraints.
    #[error("new targets, `{at}` {message}")]
    Retarget { at: String, message: String },
    #[error("the energy became NaN or infinite at iteration {iteration}: {advice}")]
    NonFinite {
        iteration: usize,
        /// What to change, for the optimiser that ran.
        advice: &'static str,
    },
}

#[cfg(test)]
mod tests;
