//! The README's main job: the paper's letter edits on the shipped glyph checkpoint
//! (bolder, italic, taller; each with a pin on the left of the bowl) and one 3D edit
//! (raising a table's top), each run with the baseline and the full method.

use crate::bundle::{BundleOptions, Comparison, compare_into, save_json};
use crate::source::{ModelSource, open_editable};
use crate::{Context, Editable, Result, invalid};
use idrag_drag::EditSpec;
use idrag_sdf::first_entry;
use std::path::PathBuf;

/// Where the demo reads and writes.
#[derive(Clone, Debug)]
pub struct DemoOptions {
    pub out: PathBuf,
    /// The glyph checkpoint.
    pub glyphs: PathBuf,
    /// The table checkpoint; the procedural table when it is absent.
    pub tables: PathBuf,
}

impl Default for DemoOptions {
    fn default() -> Self {
        DemoOptions {
            out: "demo-out".into(),
            glyphs: "checkpoints/glyphs".into(),
            tables: "checkpoints/tables".into(),
        }
    }
}

/// One finished demo edit: `out/name/{compare.png, ours/, baseline/, edit.json}`.
pub struct DemoEdit {
    pub name: &'static str,
    pub what: String,
    pub comparison: Comparison,
}

/// The first point where the field at its θ enters the inside from `from` along
/// `dir` (a unit vector), within distance `reach`, searched at `samples` steps.
fn surface_hit(
    model: &Editable,
    from: [f64; 3],
    dir: [f64; 3],
    (reach, samples): (f64, usize),
) -> Option<[f64; 3]> {
    let sdf = model.sdf_at(&model.theta());
    let t = first_entry(sdf.as_ref(), from, dir, 0.0, reach, samples)?.interpolated();
    Some([0, 1, 2].map(|k| from[k] + t * dir[k]))
}

/// Runs the demo; `progress` gets (edit name, method, iteration, of, E) and `done`
/// each edit as it finishes.
pub fn run_demo(
    o: &DemoOptions,
    progress: &mut dyn FnMut(&str, &str, usize, usize, f64),
    done: &mut dyn FnMut(&DemoEdit),
) -> Result<()> {
    std::fs::create_dir_all(&o.out)
        .with_context(|| format!("cannot create `{}`", o.out.display()))?;
    let glyphs = open_editable(&ModelSource::checkpoint_shape(
        o.glyphs.display().to_string(),
        0,
    ))
    .with_context(|| {
        format!(
            "the demo needs the glyph checkpoint `{}`",
            o.glyphs.display()
        )
    })?;
    let hit = |from: [f64; 2], dir: [f64; 2], what: &str| -> Result<[f64; 2]> {
        match surface_hit(
            &glyphs,
            [from[0], from[1], 0.0],
            [dir[0], dir[1], 0.0],
            (2.0, 400),
        ) {
            Some(p) => Ok([p[0], p[1]]),
            None => invalid!("the glyph has no surface {what}"),
        }
    };
    // Points of the letter found from the outside, so the demo fits any glyph.
    let right = hit([1.0, 0.0], [-1.0, 0.0], "to the right")?;
    let left = hit([-1.0, -0.35], [1.0, 0.0], "to the left of the bowl")?;
    let top = hit([right[0] - 0.05, 1.0], [0.0, -1.0], "above the stem")?;
    let p = |v: &[f64; 2]| format!("[{:.5}, {:.5}]", v[0], v[1]);
    // Levenberg–Marquardt with continuation, the default (`idrag bench neural-drag`).
    let solver = r#""solver": {"method": "lm"}"#;
    let letters = [
        (
            "glyph-bolder",
            "bolder: drag the stem outward with the curvature term, the left side pinned",
            format!(
                r#"{{"constraints": [
                  {{"kind": "drag", "source": {}, "target": [{:.5}, {:.5}], "terms": {{"curvature": 0.01}}}},
                  {{"kind": "pin", "point": {}, "terms": {{"orientation": 0.01}}}}], {solver}}}"#,
                p(&right),
                right[0] + 0.08,
                right[1],
                p(&left)
            ),
        ),
        (
            "glyph-italic",
            "italic: tilt the stem by 15 degrees where it is, the left side pinned",
            format!(
                r#"{{"constraints": [
                  {{"kind": "pin", "point": {}, "terms": {{"tilt": {{"weight": 0.5, "angle_deg": -15}}}}}},
                  {{"kind": "pin", "point": {}}}], {solver}}}"#,
                p(&right),
                p(&left)
            ),
        ),
        (
            "glyph-taller",
            "taller: drag the top of the stem up, keeping its orientation, the left side pinned",
            format!(
                r#"{{"constraints": [
                  {{"kind": "drag", "source": {}, "target": [{:.5}, {:.5}], "terms": {{"orientation": 0.01, "curvature": 0.01}}}},
                  {{"kind": "pin", "point": {}, "terms": {{"orientation": 0.01}}}}], {solver}}}"#,
                p(&top),
                top[0],
                top[1] + 0.1,
                p(&left)
            ),
        ),
    ];
    let mut run = |name: &'static str, what: String, model: &Editable, json: &str, res| {
        let spec = EditSpec::from_json(json).with_context(|| format!("demo edit {name}"))?;
        let dir = o.out.join(name);
        let opts = BundleOptions {
            size: 384,
            mesh_resolution: res,
        };
        let comparison = compare_into(model, &spec, &dir, opts, &mut |m, i, n, e| {
            progress(name, m, i, n, e)
        })?;
        save_json(&spec, &dir.join("edit.json"))?;
        done(&DemoEdit {
            name,
            what,
            comparison,
        });
        Ok::<(), crate::AppError>(())
    };
    for (name, what, json) in &letters {
        run(name, what.to_string(), &glyphs, json, 128)?;
    }

    // One 3D edit: raise a table's top, on the shipped tables decoder when it is
    // there, else on the procedural table.
    let tables = crate::shipped::locate(&o.tables)?;
    let neural = tables.join("latest.json").is_file();
    let table = open_editable(&if neural {
        ModelSource::checkpoint_shape(tables.display().to_string(), 0)
    } else {
        ModelSource::named("table")
    })?;
    let Some(top_hit) = surface_hit(&table, [0.0, 1.0, 0.0], [0.0, -1.0, 0.0], (1.998, 999)) else {
        return invalid!("the table has no top above its centre");
    };
    let y = top_hit[1];
    let json = format!(
        r#"{{"constraints": [{{"kind": "drag", "source": [0.0, {y:.5}, 0.0], "target": [0.0, {:.5}, 0.0],
             "terms": {{"orientation": 0.01, "curvature": 0.01}}}}],
           "solver": {{"method": "lm"}}}}"#,
        y + 0.04
    );
    let what = format!(
        "drag the centre of the table top up by 0.04 ({})",
        if neural {
            format!("shipped decoder {}, shape 0", o.tables.display())
        } else {
            "procedural table".into()
        }
    );
    run("table-raise", what, &table, &json, 96)
}
