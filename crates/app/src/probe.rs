//! Probing a field at points: value, gradient, Hessian, normal and principal
//! curvatures (docs/method.md, "Derivatives"), on the field's own derivative path or, for a mesh, by
//! finite differences of its signed distance.

use crate::{Opened, Result, invalid, refuse, with_field};
use idrag_field::{Field, Probe};

/// Which derivatives a probe uses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ProbePath {
    /// Stacked burn autodiff (every tensor-built field).
    #[default]
    Reference,
    /// Forward-mode jets through a decoder's layers.
    Fast,
}

/// The probes and how they were computed.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ProbeReport {
    pub field: String,
    /// `reference`, `fast` or `finite_differences` (meshes).
    pub path: &'static str,
    pub points: Vec<Probe>,
}

/// Parses `X,Y` or `X,Y,Z`.
pub fn parse_point(s: &str) -> Result<Vec<f64>> {
    let v: std::result::Result<Vec<f64>, _> =
        s.split(',').map(|c| c.trim().parse::<f64>()).collect();
    match v {
        Err(_) => refuse!("point", "`{s}` is not X,Y or X,Y,Z"),
        Ok(v) if !v.iter().all(|x| x.is_finite()) => {
            refuse!("point", "`{s}` holds a NaN or infinite number")
        }
        Ok(v) => Ok(v),
    }
}

/// Probes `opened` at points given as text (`X,Y` or `X,Y,Z`); refuses a point of
/// the wrong dimension, the fast path on a field without one, and a field that is
/// not finite at a point (a NaN beside plausible numbers would look like a result).
pub fn probe(opened: &Opened, points: &[String], path: ProbePath) -> Result<ProbeReport> {
    let dim = opened.dim();
    let parsed: Vec<Vec<f64>> = points
        .iter()
        .map(|s| parse_point(s))
        .collect::<Result<_>>()?;
    for (s, p) in points.iter().zip(&parsed) {
        if p.len() != dim {
            return refuse!(
                "point",
                "`{s}` has {} coordinates; the model is {dim}D",
                p.len()
            );
        }
    }
    probe_points(opened, &parsed, path)
}

/// [`probe`] at points given as numbers, each of the model's dimension and finite.
pub fn probe_points(opened: &Opened, parsed: &[Vec<f64>], path: ProbePath) -> Result<ProbeReport> {
    let fast = path == ProbePath::Fast;
    let report = match opened {
        Opened::Editable(e) => {
            if fast && !with_field!(e, f => f.has_fast_path()) {
                return refuse!(
                    "path",
                    "fast (forward-mode jets) is for checkpoints (decoders); use the reference path"
                );
            }
            ProbeReport {
                field: e.describe(),
                path: if fast { "fast" } else { "reference" },
                points: with_field!(e, f => idrag_field::probe_by(f, &f.theta0(), parsed, fast)),
            }
        }
        Opened::Mesh(m) => {
            let sd = |p: &[f64]| {
                m.distance
                    .signed_distance([p[0] as f32, p[1] as f32, p[2] as f32]) as f64
            };
            ProbeReport {
                field: format!("mesh `{}` (signed distance)", m.path.display()),
                path: "finite_differences",
                points: idrag_field::probe_by_differences(3, &sd, parsed, 1e-3),
            }
        }
    };
    for p in &report.points {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        let hessian_finite = p.hessian.iter().all(|r| finite(r));
        if !(p.value.is_finite() && finite(&p.gradient) && hessian_finite) {
            return invalid!(
                "the field is not finite at {:?}: value {}, gradient {:?}{}",
                p.point,
                p.value,
                p.gradient,
                if hessian_finite {
                    ""
                } else {
                    ", Hessian not finite"
                }
            );
        }
    }
    Ok(report)
}
