//! What an edit reports (`report.json`): why it stopped, each constraint's terms and
//! residual before and after, and the notes a reader needs when an edit ends short
//! of its constraints (which ones, and which parameters were in the way).

use crate::constraint::{Constraint, Kind};
use crate::energy::TermValues;
use serde::Serialize;

/// Why the solver stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// All iterations ran.
    Iterations,
    /// The relative tolerance fired (`stop_tolerance` over `stop_window`).
    Converged,
    /// The energy reached `stop_energy`.
    EnergyThreshold,
    /// No parameter moved by more than `stop_step` in an iteration.
    SmallStep,
    /// The caller asked the solver to stop ([`crate::SolveOptions::cancel`]); θ is where it was then.
    Cancelled,
}

/// One constraint in the report.
#[derive(Clone, Debug, Serialize)]
pub struct ConstraintReport {
    pub kind: Kind,
    pub source: Vec<f64>,
    pub target: Vec<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub given: Option<Vec<f64>>,
    pub weights: TermValues,
    pub terms_before: TermValues,
    pub terms_after: TermValues,
    /// `|f(θ, q)|` for drags and pins; for floating points, the distance moved.
    pub residual: f64,
    /// Floating points: where the point ended.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub final_position: Option<Vec<f64>>,
    pub curvature_target: Vec<f64>,
    pub curvature_before: Vec<f64>,
    pub curvature_after: Vec<f64>,
}

/// `report.json`.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    pub field: String,
    pub baseline: bool,
    /// `lm` or `adam`.
    pub method: &'static str,
    /// The metric LM's step on a decoder's latent was measured in
    /// ([`crate::StepMetric::name`]); none for Adam and procedural models.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub metric: Option<String>,
    pub parameter_names: Vec<String>,
    pub theta0: Vec<f64>,
    pub theta: Vec<f64>,
    pub frozen: Vec<String>,
    pub energy_before: f64,
    pub energy_after: f64,
    pub iterations: usize,
    pub steps: usize,
    pub stop_reason: StopReason,
    pub stop_tolerance: Option<f64>,
    /// `reference` (stacked autodiff), `fast` (jets on burn tensors) or `kernel`.
    pub path: &'static str,
    /// `f32` or `f64`.
    pub precision: &'static str,
    pub seconds: f64,
    pub notes: Vec<String>,
    pub constraints: Vec<ConstraintReport>,
    /// The energy every `energy_trace_every` iterations (of the last step), at most
    /// [`idrag_limits::ENERGY_TRACE`] entries.
    pub energy_trace: Vec<f64>,
    pub energy_trace_every: usize,
}

/// The edited parameters and the report.
#[derive(Clone, Debug)]
pub struct EditResult {
    pub theta: Vec<f64>,
    pub constraints: Vec<Constraint>,
    pub floating: Vec<Vec<f64>>,
    pub report: Report,
}

/// A drag or pin residual above this, with a parameter on a bound, is worth a note.
const RESIDUAL_NOTED: f64 = 1e-4;

/// A latent code this many times farther from the training codes' mean than the
/// farthest of them (in [`idrag_field::CodeSpread::distance`]) is noted.
pub(crate) const FAR_FROM_TRAINING: f64 = 1.5;

/// One note naming the floating points that end outside the box `[-a, a]^dim`
/// (`a` the field's domain, else 1: what meshes and pictures cover): a curvature or
/// orientation target no nearby point meets pushes a free point away without end.
pub(crate) fn floating_outside(
    reports: &[ConstraintReport],
    domain: Option<f64>,
) -> Option<String> {
    let a = domain.unwrap_or(1.0);
    let out: Vec<String> = reports
        .iter()
        .enumerate()
        .filter_map(|(i, c)| {
            let x = c.final_position.as_ref()?;
            let far = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            (far > a || far.is_nan()).then(|| {
                let at: Vec<String> = (x.iter())
                    .map(|&v| idrag_limits::show((v * 1e4).round() / 1e4))
                    .collect();
                format!("constraints[{i}] at ({})", at.join(", "))
            })
        })
        .collect();
    (!out.is_empty()).then(|| {
        format!(
            "{} {} outside the domain [-{a}, {a}]^{} that meshes and pictures cover: no point on the surface meets {} terms there, so the free point was pushed away; a smaller curvature change (alpha nearer 1) or a level-set weight keeps it on the shape",
            out.join(", "),
            if out.len() == 1 { "ends" } else { "end" },
            reports[0].source.len(),
            if out.len() == 1 { "its" } else { "their" },
        )
    })
}

/// One note naming the constraints whose `alpha: "offset"` target was held at its
/// floor ([`crate::Alpha::clamped`]): the drag passes the centre of curvature.
pub(crate) fn offset_clamped(constraints: &[crate::constraint::Constraint]) -> Option<String> {
    let clamped: Vec<String> = (constraints.iter().enumerate())
        .filter(|(_, c)| c.curvature_clamped())
        .map(|(i, _)| format!("constraints[{i}]"))
        .collect();
    let floor = crate::Alpha::OFFSET_FLOOR;
    (!clamped.is_empty()).then(|| {
        format!(
            "{}: alpha \"offset\" asks for κ/(1 + κd), but the drag passes the centre of curvature (1 + κd ≤ {floor}), where the offset surface has a cusp; the target curvature is held at {}κ there",
            clamped.join(", "),
            1.0 / floor
        )
    })
}

/// One note naming the drags and pins that end off the surface, worst first, and by
/// how much: constraints that contradict each other (one source to two targets, a
/// drag and a pin at one point) or ask for a shape the model cannot take end with a
/// least-squares compromise, and the report says so.
pub(crate) fn constraints_off(reports: &[ConstraintReport]) -> Option<String> {
    const LISTED: usize = 8;
    let mut off: Vec<(usize, &ConstraintReport)> = reports
        .iter()
        .enumerate()
        .filter(|(_, c)| c.kind != Kind::Floating && c.residual > RESIDUAL_NOTED)
        .collect();
    if off.is_empty() {
        return None;
    }
    off.sort_by(|a, b| b.1.residual.total_cmp(&a.1.residual));
    let mut list: Vec<String> = off
        .iter()
        .take(LISTED)
        .map(|(i, c)| format!("constraints[{i}] ({}) by {:.2e}", c.kind.name(), c.residual))
        .collect();
    if off.len() > LISTED {
        list.push(format!("and {} more", off.len() - LISTED));
    }
    Some(if reports.len() == 1 {
        format!(
            "{} ends off the surface: the solve found no shape that meets it (one beyond the model, or more iterations needed), so this is the closest it came",
            list[0]
        )
    } else {
        format!(
            "{} of {} constraints end off the surface: {}; the solve found no shape that meets them all (they contradict each other, ask for a shape beyond the model, or need more iterations), so this is the least-squares compromise",
            off.len(),
            reports.len(),
            list.join(", ")
        )
    })
}

/// One note naming the free parameters that end on a bound of their range while a
/// drag or pin stays off the surface: the edit asks for a shape outside the model's
/// range.
pub(crate) fn bounds_in_the_way(
    names: &[String],
    bounds: Option<&[(f64, f64)]>,
    frozen: &[bool],
    theta: &[f64],
    reports: &[ConstraintReport],
) -> Option<String> {
    let worst = reports
        .iter()
        .filter(|c| c.kind != Kind::Floating)
        .map(|c| c.residual)
        .fold(0.0, f64::max);
    let bounds = bounds.filter(|_| worst > RESIDUAL_NOTED)?;
    let held: Vec<(&String, &str, f64)> = bounds
        .iter()
        .enumerate()
        .filter(|&(i, _)| !frozen[i])
        .filter_map(|(i, &(lo, hi))| {
            let tol = 1e-9 * (hi - lo).abs().max(1e-300);
            if theta[i] <= lo + tol {
                Some((&names[i], "lower", lo))
            } else if theta[i] >= hi - tol {
                Some((&names[i], "upper", hi))
            } else {
                None
            }
        })
        .collect();
    let off = format!("while a constraint stays {worst:.2e} off the surface");
    match held.as_slice() {
        [] => None,
        [(name, side, v)] => Some(format!(
            "`{name}` ends on its {side} bound {v} {off}: the edit asks for `{name}` beyond its range"
        )),
        many => Some(format!(
            "{} end on their bounds {off}: the edit asks for them beyond their ranges",
            many.iter()
                .map(|(name, side, v)| format!("`{name}` ({side} bound {v})"))
                .collect::<Vec<_>>()
                .join(", ")
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn floating_at(x: Vec<f64>) -> ConstraintReport {
        ConstraintReport {
            kind: Kind::Floating,
            source: vec![0.3, 0.0],
            target: vec![0.3, 0.0],
            given: None,
            weights: TermValues::default(),
            terms_before: TermValues::default(),
            terms_after: TermValues::default(),
            residual: 0.0,
            final_position: Some(x),
            curvature_target: vec![],
            curvature_before: vec![],
            curvature_after: vec![],
        }
    }

    #[test]
    fn a_floating_point_that_ends_outside_the_domain_is_named() {
        let inside = floating_at(vec![0.9, -1.0]);
        assert_eq!(floating_outside(std::slice::from_ref(&inside), None), None);
        let far = floating_at(vec![259_519.0, 0.2]);
        let note = floating_outside(&[inside, far], Some(1.0)).unwrap();
        assert!(
            note.starts_with("constraints[1] at (259519, 0.2) ends outside the domain [-1, 1]^2"),
            "{note}"
        );
    }
}
