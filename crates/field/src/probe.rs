//! Everything about a field at a point, in plain numbers.

use crate::curvature::{curvatures, normal};
use crate::reference::derivatives;
use crate::Field;
use serde::Serialize;

/// Below this `|∇f|` the normal and curvatures are not meaningful.
pub const SMALL_GRADIENT: f64 = 1e-6;

/// The differential quantities at one point (the JSON of `idrag probe`).
#[derive(Clone, Debug, Serialize)]
pub struct Probe {
    pub point: Vec<f64>,
    pub value: f64,
    pub gradient: Vec<f64>,
    pub gradient_norm: f64,
    /// Row-major `dim × dim`.
    pub hessian: Vec<Vec<f64>>,
    pub normal: Vec<f64>,
    /// 3D `[κ₁, κ₂]` with `κ₁ ≥ κ₂`; 2D `[κ]`. Convex is positive.
    pub curvatures: Vec<f64>,
    /// Set when `|∇f|` < 1e-6: normal and curvatures are then unreliable.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub warning: Option<String>,
}

/// Probes `field` with parameters `theta` at `points` (reference path).
pub fn probe<F: Field>(field: &F, theta: &[f64], points: &[Vec<f64>]) -> Vec<Probe> {
    let d = field.dim();
    derivatives(field, theta, points)
        .into_iter()
        .zip(points)
        .map(|(pd, p)| {
            let len = pd.grad.iter().map(|v| v * v).sum::<f64>().sqrt();
            Probe {
                point: p.clone(),
                value: pd.value,
                gradient: pd.grad.clone(),
                gradient_norm: len,
                hessian: pd.hess.chunks(d).map(|r| r.to_vec()).collect(),
                normal: normal(&pd.grad),
                curvatures: curvatures(&pd.grad, &pd.hess),
                warning: (len < SMALL_GRADIENT)
                    .then(|| format!("|∇f| = {len:.2e}: the normal and curvatures are not defined here")),
            }
        })
        .collect()
}
