//! Everything about a field at a point, in plain numbers.

use crate::Field;
use crate::curvature::{curvatures, normal};
use crate::reference::derivatives_by;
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
    probe_by(field, theta, points, false)
}

/// As [`probe`], through the field's fast path (jets) when `fast`.
pub fn probe_by<F: Field>(field: &F, theta: &[f64], points: &[Vec<f64>], fast: bool) -> Vec<Probe> {
    let d = field.dim();
    derivatives_by(field, theta, points, fast)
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
                warning: (len < SMALL_GRADIENT).then(|| {
                    format!("|∇f| = {len:.2e}: the normal and curvatures are not defined here")
                }),
            }
        })
        .collect()
}

/// Probes a field known only by its values (a mesh's signed distance) by central
/// differences with step `h`: gradient `O(h²)`, Hessian `O(h²)`, so curvatures are
/// only as good as the field is smooth at the scale `h`.
pub fn probe_by_differences(
    dim: usize,
    f: &dyn Fn(&[f64]) -> f64,
    points: &[Vec<f64>],
    h: f64,
) -> Vec<Probe> {
    points
        .iter()
        .map(|p| {
            let at = |dx: &[(usize, f64)]| {
                let mut y = p.clone();
                for &(i, v) in dx {
                    y[i] += v;
                }
                f(&y)
            };
            let grad: Vec<f64> = (0..dim)
                .map(|i| (at(&[(i, h)]) - at(&[(i, -h)])) / (2.0 * h))
                .collect();
            let mut hess = vec![0.0; dim * dim];
            for i in 0..dim {
                for j in 0..dim {
                    hess[i * dim + j] =
                        (at(&[(i, h), (j, h)]) - at(&[(i, h), (j, -h)]) - at(&[(i, -h), (j, h)])
                            + at(&[(i, -h), (j, -h)]))
                            / (4.0 * h * h);
                }
            }
            let len = grad.iter().map(|v| v * v).sum::<f64>().sqrt();
            Probe {
                point: p.clone(),
                value: f(p),
                normal: normal(&grad),
                curvatures: curvatures(&grad, &hess),
                gradient_norm: len,
                hessian: hess.chunks(dim).map(|r| r.to_vec()).collect(),
                gradient: grad,
                warning: Some(format!(
                    "finite differences with step {h} (the field is not built from tensor ops)"
                )),
            }
        })
        .collect()
}
