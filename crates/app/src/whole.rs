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
use std::borrow::Cow;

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

/// An edit's result with the surface its parts were counted on: the mesh a front
/// end writes or draws next, so that the check costs no second meshing.
pub struct Edited {
    pub result: EditResult,
    /// The result's surface at [`PARTS_RESOLUTION`], when the check meshed it.
    surface: Option<Mesh>,
}

impl Edited {
    /// The check's mesh of the result at [`PARTS_RESOLUTION`], when it made one.
    pub fn checked_surface(&self) -> Option<&Mesh> {
        self.surface.as_ref()
    }

    /// The result's surface at `resolution` (the check's mesh when it has that
    /// resolution).
    pub fn surface(&self, model: &Editable, resolution: usize) -> Result<Cow<'_, Mesh>> {
        match &self.surface {
            Some(mesh) if resolution == PARTS_RESOLUTION => Ok(Cow::Borrowed(mesh)),
            _ => crate::bundle::surface(model.sdf_at(&self.result.theta).as_ref(), resolution)
                .map(Cow::Owned),
        }
    }
}

/// The parts of `model`'s surface at θ, on [`PARTS_RESOLUTION`], with that mesh
/// (`None` in 2D, or when it has no surface).
fn parts_at(model: &Editable, theta: &[f64]) -> Option<(usize, Mesh)> {
    let mesh = crate::bundle::surface(model.sdf_at(theta).as_ref(), PARTS_RESOLUTION).ok()?;
    (!mesh.faces.is_empty()).then(|| (parts(&mesh), mesh))
}

/// Solves `spec` on `model` (a decoder's edit checked for parts, see the module
/// docs; other models as they are).
pub fn solve(model: &Editable, spec: &EditSpec, options: SolveOptions) -> Result<Edited> {
    solve_then(model, spec, options, &mut |_| {})
}

/// [`solve`], telling `solved` the solve's result before its parts are checked,
/// when they are (a decoder's 3D edit, not cancelled): the check meshes the result
/// at [`PARTS_RESOLUTION`], most of a live release's time, and a front end can
/// show the result's surface meanwhile.
pub fn solve_then(
    model: &Editable,
    spec: &EditSpec,
    options: SolveOptions,
    solved: &mut dyn FnMut(&EditResult),
) -> Result<Edited> {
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
        return Ok(Edited {
            result: first,
            surface: None,
        });
    }
    solved(&first);
    // One part after the edit cannot be more than it started with: the start's
    // surface is meshed only when the result has several.
    let (after, surface) = parts_at(model, &first.theta).unzip();
    let after = after.unwrap_or(0);
    let before = match after {
        0 | 1 => None,
        _ => parts_at(model, &first.report.theta0).map(|(n, _)| n),
    };
    let Some(before) = before.filter(|&b| after > b) else {
        return Ok(Edited {
            result: first,
            surface,
        });
    };
    let (mut kept, mut now, mut surface) = (first, after, surface);
    if spec.solver.method == Optimizer::Lm {
        let mut shorter = spec.clone();
        shorter.solver.continuation_length *= SHORTER;
        let again = run(&shorter)?;
        let (parts_again, mesh_again) = parts_at(model, &again.theta).unzip();
        let parts_again = parts_again.unwrap_or(0);
        if again.report.stop_reason != StopReason::Cancelled && parts_again < after {
            (kept, now, surface) = (again, parts_again, mesh_again);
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
    Ok(Edited {
        result: kept,
        surface,
    })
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
        let torn = parts_at(&vase, &plain.theta).unwrap().0;
        let before = parts_at(&vase, &plain.report.theta0).unwrap().0;
        assert!(
            torn > before + 2,
            "the plain solve tears it: {torn} parts against {before}"
        );
        let edited = solve(&vase, &spec, SolveOptions::default()).unwrap();
        let kept = parts(&edited.surface(&vase, PARTS_RESOLUTION).unwrap());
        let checked = edited.result;
        assert_eq!(
            parts_at(&vase, &checked.theta).unwrap().0,
            kept,
            "the kept mesh is the result's"
        );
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

    /// The table of `checkpoints/tables` shape 0, its top raised by 0.14 (the
    /// shipped examples/edits/table-raise-codes.json): in the training codes' metric the level-set
    /// edit keeps the legs' width within 0.006 and the footprint within 0.015; in
    /// the Euclidean one the legs swell by more.
    #[test]
    fn the_codes_metric_raises_a_table_top_without_swelling_its_legs() {
        let table = open_editable(&ModelSource {
            model: "checkpoints/tables".into(),
            shape: Some(0),
            ..Default::default()
        })
        .unwrap();
        let example = crate::examples::example("table-raise-codes").unwrap();
        let codes = EditSpec::from_json(example.spec.text).unwrap();
        let mut latent = codes.clone();
        latent.solver.metric = None;
        let measure = |theta: &[f64], mesh: &Mesh| -> [f64; 3] {
            let (lo, hi) = mesh.bounds().unwrap();
            [
                legs(table.sdf_at(theta).as_ref(), lo[1], hi[1]),
                f64::from(hi[0] - lo[0]),
                f64::from(hi[2] - lo[2]),
            ]
        };
        let theta0 = table.theta();
        let before = measure(
            &theta0,
            &crate::bundle::surface(table.sdf_at(&theta0).as_ref(), 128).unwrap(),
        );
        let raised = |spec: &EditSpec| {
            let e = solve(&table, spec, SolveOptions::baseline()).unwrap();
            assert!(e.result.report.constraints[0].residual < 1e-4);
            let mesh = e.surface(&table, PARTS_RESOLUTION).unwrap();
            let m = measure(&e.result.theta, &mesh);
            [m[0] - before[0], m[1] - before[1], m[2] - before[2]]
        };
        let (c, l) = (raised(&codes), raised(&latent));
        eprintln!(
            "legs {:.4}, width, depth of {before:?}: codes {c:?}, latent {l:?}",
            before[0]
        );
        assert!(
            c[0].abs() <= 0.006 && c[1].abs() <= 0.015 && c[2].abs() <= 0.015,
            "codes: {c:?}"
        );
        assert!(l[0] > 0.006, "the Euclidean step swells the legs: {l:?}");
    }

    /// The mean width of the leg in the `x, z > 0.1` quadrant at 45, 55 and 65 %
    /// of the height between `floor` and `top`: the diameter of a disc of the area
    /// inside the surface on a 251² grid of that quadrant's slice.
    fn legs(sdf: &dyn idrag_sdf::Sdf, floor: f32, top: f32) -> f64 {
        let n = 251;
        let at = |i: usize| 0.1 + 0.5 * i as f32 / (n - 1) as f32;
        let cell = f64::from(at(1) - at(0));
        let widths: Vec<f64> = [0.45f32, 0.55, 0.65]
            .iter()
            .map(|frac| {
                let y = floor + frac * (top - floor);
                let points: Vec<[f32; 3]> = (0..n * n).map(|k| [at(k % n), y, at(k / n)]).collect();
                let mut values = vec![0.0; points.len()];
                sdf.eval_batch(&points, &mut values);
                let inside = values.iter().filter(|&&v| v < 0.0).count() as f64;
                2.0 * (inside * cell * cell / std::f64::consts::PI).sqrt()
            })
            .collect();
        widths.iter().sum::<f64>() / 3.0
    }
}
