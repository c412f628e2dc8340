//! The derivative paths: every way of computing an edit's energy `E(θ, x)` (docs/method.md,
//! eqs. 1–7) with `∂E/∂θ` and `∂E/∂x` implements [`EnergyPath`], and a field names
//! the paths it has through [`EditField`], so the solver asks the field instead of
//! looking at what kind of field it is.
//!
//! | path | fields | how |
//! |---|---|---|
//! | `reference` | every field | stacked burn autodiff of the tensor-built field |
//! | `fast` | decoders | forward-mode jets through the layers, on burn tensors |
//! | `kernel` f32 / f64 | decoders | the hand-written matrix kernel ([`KernelPath`]) |
//! | `kernel` | procedural models | forward jets of the model tree ([`ProceduralPath`]) |
//!
//! All give the same numbers to their precision; the conformance suite
//! ([`crate::conformance`], feature `conformance`) checks each against finite
//! differences and against the reference path.

use crate::DragError;
use crate::constraint::Constraint;
use crate::energy::{Evaluation, Residuals, evaluate};
use crate::kernel_path::KernelPath;
use crate::procedural_path::ProceduralPath;
use crate::spec::{DerivativePath, Precision, SolverSpec};
use crate::surface_metric::SurfaceMotion;
use burn_backend::FloatDType;
use idrag_field::{Field, NeuralField, ProceduralField};

/// Where an energy is evaluated: the constraints, θ, the points `xs` (the
/// constraints' targets, or where floating points are), the method (`baseline`:
/// level-set terms only) and whether the report's extras are needed (`full`; else a
/// path may skip terms of zero weight, energy and gradients stay exact).
#[derive(Clone, Copy)]
pub struct At<'a> {
    pub constraints: &'a [Constraint],
    pub theta: &'a [f64],
    pub xs: &'a [Vec<f64>],
    pub baseline: bool,
    pub full: bool,
}

/// One way of computing an edit's energy and its gradients.
pub trait EnergyPath {
    /// `reference`, `fast` or `kernel` (the report's `path`; the hand-written
    /// kernels by default).
    fn name(&self) -> &'static str {
        "kernel"
    }
    /// `f32` or `f64` (the report's `precision`).
    fn precision(&self) -> &'static str {
        "f64"
    }
    /// `E`, its terms, `f` and the curvatures at the points, `∂E/∂θ` and `∂E/∂x`.
    fn evaluate(&mut self, at: At<'_>) -> Evaluation;
    /// The residuals `r` with `E = |r|²` (every weighted term, see [`Residuals`]) and,
    /// with `jacobian`, `∂r/∂θ` and `∂r/∂x`: what Levenberg–Marquardt steps on.
    fn residuals(&mut self, at: At<'_>, jacobian: bool) -> Residuals;
}

/// Burn autodiff on any field: stacked `Autodiff` (the reference), or forward jets
/// through a decoder's layers (`fast`).
pub struct BurnPath<'f, F> {
    pub field: &'f F,
    pub fast: bool,
    pub dtype: FloatDType,
}

impl<F: Field> EnergyPath for BurnPath<'_, F> {
    fn name(&self) -> &'static str {
        if self.fast { "fast" } else { "reference" }
    }
    fn precision(&self) -> &'static str {
        match self.dtype {
            FloatDType::F32 => "f32",
            _ => "f64",
        }
    }
    fn evaluate(&mut self, at: At<'_>) -> Evaluation {
        evaluate(self.field, at, self.fast, self.dtype)
    }
    fn residuals(&mut self, at: At<'_>, jacobian: bool) -> Residuals {
        crate::energy::residuals(self.field, at, self.fast, self.dtype, jacobian)
    }
}

/// A field an edit can run on: it hands the solver the derivative path that
/// `solver.path` and `solver.precision` ask for (`auto`: its fastest).
pub trait EditField: Field {
    fn energy_path<'a>(
        &'a self,
        constraints: &[Constraint],
        solver: &SolverSpec,
        baseline: bool,
    ) -> Result<Box<dyn EnergyPath + 'a>, DragError>;
    /// The surface whose normal motion the `surface` step metric measures (decoders;
    /// `None`: the field has none, and its parameters are measured as under `latent`).
    fn surface_motion(&self) -> Option<SurfaceMotion> {
        None
    }
}

/// The burn path's float type: f64 unless f32 is asked for.
fn burn_dtype(p: Precision) -> FloatDType {
    match p {
        Precision::F32 => FloatDType::F32,
        Precision::F64 | Precision::Auto => FloatDType::F64,
    }
}

impl EditField for ProceduralField {
    fn energy_path<'a>(
        &'a self,
        constraints: &[Constraint],
        s: &SolverSpec,
        _baseline: bool,
    ) -> Result<Box<dyn EnergyPath + 'a>, DragError> {
        Ok(match s.path {
            DerivativePath::Auto | DerivativePath::Kernel => {
                Box::new(ProceduralPath::new(&self.model, constraints))
            }
            DerivativePath::Fast => {
                return Err(DragError::Solver {
                    at: "solver.path".into(),
                    message: format!(
                        "`fast` is only for decoders; {} has the reference path",
                        self.describe()
                    ),
                });
            }
            DerivativePath::Reference => Box::new(BurnPath {
                field: self,
                fast: false,
                dtype: burn_dtype(s.precision),
            }),
        })
    }
}

impl EditField for NeuralField {
    fn energy_path<'a>(
        &'a self,
        constraints: &[Constraint],
        s: &SolverSpec,
        baseline: bool,
    ) -> Result<Box<dyn EnergyPath + 'a>, DragError> {
        let burn = |fast| -> Box<dyn EnergyPath + 'a> {
            Box::new(BurnPath {
                field: self,
                fast,
                dtype: burn_dtype(s.precision),
            })
        };
        Ok(match (s.path, s.precision) {
            (DerivativePath::Auto | DerivativePath::Kernel, Precision::F64) => {
                Box::new(KernelPath::<f64>::new(&self.mlp, constraints, baseline))
            }
            (DerivativePath::Auto | DerivativePath::Kernel, _) => {
                Box::new(KernelPath::<f32>::new(&self.mlp, constraints, baseline))
            }
            (DerivativePath::Fast, _) => burn(true),
            (DerivativePath::Reference, _) => burn(false),
        })
    }
    fn surface_motion(&self) -> Option<SurfaceMotion> {
        SurfaceMotion::of(self)
    }
}
