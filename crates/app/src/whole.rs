//! Edits that come apart: a decoder drag whose step tears a part loose (a leg, a
//! stretcher) ends with more connected parts than the shape it started from. Every
//! front end solves through [`solve`], which counts the parts of the surface before
//! and after, solves such an edit again in shorter continuation increments (a long
//! increment is what leaps through a shape the decoder never learned), keeps the
//! result with fewer parts, and says in the report's notes what it found.

use crate::source::Editable;
use crate::{Result, with_field};
use idrag_drag::{EditResult, EditSpec, Optimizer, SolveOptions, StopReason};
use idrag_mesh::Mesh;

/// The grid the parts are counted on: the resolution `idrag edit` writes after.obj
/// at and `bench neural-drag` compares on, fine enough for a vase's wall (0.012; on
/// a 64³ grid an unedited vase already falls into pieces).
pub const PARTS_RESOLUTION: usize = 128;

/// A retry's continuation increments, as a share of the first solve's.
const SHORTER: f64 = 0.25;

/// The connected parts of a mesh that hold at least 0.5 % of its faces (marching
/// cubes leaves specks of a few faces where a decoder grazes zero; those are not
/// parts).
pub fn parts(mesh: &Mesh) -> usize {
    let sizes = mesh.component_sizes();
    let total: usize = sizes.iter().sum();
    sizes.iter().filter(|&&s| s * 200 >= total).count()
}

/// The parts of `model`'s surface at θ, on [`PARTS_RESOLUTION`] (`None` in 2D, or
/// when it has no surface).
fn parts_at(model: &Editable, theta: &[f64]) -> Option<usize> {
    let mesh = crate::bundle::surface(model.sdf_at(theta).as_ref(), PARTS_RESOLUTION).ok()?;
    (!mesh.faces.is_empty()).then(|| parts(&mesh))
}

/// Solves `spec` on `model` (a decoder's edit checked for parts, see the module
/// docs; other models as they are).
pub fn solve(model: &Editable, spec: &EditSpec, options: SolveOptions) -> Result<EditResult> {
    let SolveOptions {
        method,
        mut progress,
        cancel,
    } = options;
    let mut run = |spec: &EditSpec| -> Result<EditResult> {
        // The caller's progress, told by every solve this makes.
        let mut relay = |i: usize, n: usize, e: f64| {
            if let Some(p) = progress.as_mut() {
                p(i, n, e)
            }
        };
        let options = SolveOptions {
            method,
            progress: Some(&mut relay),
            cancel,
        };
        Ok(with_field!(model, f => idrag_drag::solve(f, spec, options))?)
    };
    let first = run(spec)?;
    let checked = matches!(model, Editable::Neural(_)) && model.dim() == 3;
    if !checked || first.report.stop_reason == StopReason::Cancelled {
        return Ok(first);
    }
    // One part after the edit cannot be more than it started with: the start's
    // surface is meshed only when the result has several.
    let after = parts_at(model, &first.theta).unwrap_or(0);
    if after <= 1 {
        return Ok(first);
    }
    let Some(before) = parts_at(model, &first.report.theta0) else {
        return Ok(first);
    };
    if after <= before {
        return Ok(first);
    }
    let (mut kept, mut now) = (first, after);
    if spec.solver.method == Optimizer::Lm {
        let mut shorter = spec.clone();
        shorter.solver.continuation_length *= SHORTER;
        let again = run(&shorter)?;
        let parts_again = parts_at(model, &again.theta).unwrap_or(0);
        if again.report.stop_reason != StopReason::Cancelled && parts_again < after {
            (kept, now) = (again, parts_again);
            kept.report.notes.push(format!(
                "the edit came apart into {after} parts (it started as {before}) in increments of {}; solved again in increments of {}: {now} parts",
                idrag_limits::show(spec.solver.continuation_length),
                idrag_limits::show(shorter.solver.continuation_length)
            ));
        }
    }
    if now > before {
        kept.report.notes.push(format!(
            "the surface ends in {now} parts; it started as {before}: the drag tore a part loose (the decoder has no shape between here and there that stays whole); a shorter drag, or pins on what should stay, keep it whole"
        ));
    }
    Ok(kept)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::source::{ModelSource, open_editable};

    /// A vase of the shipped decoder whose belly, dragged out by 0.023 in the default
    /// increments, falls into a dozen pieces (measured: 12 parts at 128³ against the
    /// unedited 2): solved again in shorter increments it stays (nearly) whole, and
    /// the report says what happened.
    #[test]
    fn an_edit_that_comes_apart_is_solved_again_and_noted() {
        let vase = open_editable(&ModelSource {
            model: "checkpoints/vases".into(),
            shape: Some(11),
            ..Default::default()
        })
        .unwrap();
        let spec = EditSpec::from_json(
            r#"{"constraints": [{"kind": "drag", "source": [0.0, -0.1769435532399502, -0.2538410934954882],
                 "target": [0.0, -0.1769435532399502, -0.23072058475017543],
                 "terms": {"level_set": 1.0, "orientation": 0.01, "curvature": 0.01}}]}"#,
        )
        .unwrap();
        let plain =
            crate::with_field!(&vase, f => idrag_drag::solve(f, &spec, SolveOptions::default()))
                .unwrap();
        let torn = parts_at(&vase, &plain.theta).unwrap();
        let before = parts_at(&vase, &plain.report.theta0).unwrap();
        assert!(
            torn > before + 2,
            "the plain solve tears it: {torn} parts against {before}"
        );
        let checked = solve(&vase, &spec, SolveOptions::default()).unwrap();
        let kept = parts_at(&vase, &checked.theta).unwrap();
        assert!(kept < torn, "{kept} parts");
        assert!(
            checked
                .report
                .notes
                .iter()
                .any(|n| n.contains(&format!("came apart into {torn} parts"))),
            "{:?}",
            checked.report.notes
        );
        assert!(checked.report.constraints[0].residual < 1e-3);
    }
}
