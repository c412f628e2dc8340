//! `idrag probe`, `idrag edit`, `idrag compare` and `idrag demo`.

use crate::commands::{within, within_u32};
use crate::fields::{FieldArgs, Loaded};
use crate::progress::bar;
use crate::with_field;
use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use idrag_drag::{EditResult, EditSpec, Kind};
use idrag_field::{Field, Probe};
use idrag_limits::{GRID_RESOLUTION, IMAGE_SIZE};
use idrag_render::{Camera, Marker, MarkerKind, draw_markers, first_entry, world_to_pixel};
use std::path::{Path, PathBuf};

/// Which derivative path `idrag probe` uses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ValueEnum)]
pub enum DerivativePath {
    /// Stacked burn autodiff (every tensor-built field).
    #[default]
    Reference,
    /// Forward-mode jets through the decoder's layers.
    Fast,
}

#[derive(Args, Debug)]
pub struct ProbeArgs {
    #[command(flatten)]
    pub field: FieldArgs,
    /// A point X,Y or X,Y,Z (repeatable).
    #[arg(long = "point", required = true, allow_hyphen_values = true)]
    pub points: Vec<String>,
    #[arg(long, value_enum, default_value_t)]
    pub path: DerivativePath,
    /// Print JSON (schema in the README).
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct EditArgs {
    #[command(flatten)]
    pub field: FieldArgs,
    /// The edit file (JSON; schema in the README, examples in examples/).
    #[arg(long)]
    pub spec: PathBuf,
    /// Output directory: report.json, result.json, before.png, after.png (and after.obj in 3D).
    #[arg(long)]
    pub out: PathBuf,
    /// Level-set terms only (libfive's drag), for comparison.
    #[arg(long)]
    pub baseline: bool,
    /// Image size in pixels (square).
    #[arg(long, default_value_t = 512, value_parser = within_u32(IMAGE_SIZE))]
    pub size: u32,
    /// Marching-cubes resolution of after.obj (3D).
    #[arg(long, default_value_t = 128, value_parser = within(GRID_RESOLUTION))]
    pub resolution: usize,
}

#[derive(Args, Debug)]
pub struct CompareArgs {
    #[command(flatten)]
    pub field: FieldArgs,
    #[arg(long)]
    pub spec: PathBuf,
    /// Output directory: compare.png (before | baseline | ours) and both reports.
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 384, value_parser = within_u32(IMAGE_SIZE))]
    pub size: u32,
    /// Marching-cubes resolution of after.obj (3D).
    #[arg(long, default_value_t = 128, value_parser = within(GRID_RESOLUTION))]
    pub resolution: usize,
}

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Where the images and reports go.
    #[arg(long, default_value = "demo-out")]
    pub out: PathBuf,
    /// The glyph checkpoint.
    #[arg(long, default_value = "checkpoints/glyphs")]
    pub glyphs: PathBuf,
}

fn parse_point(s: &str) -> Result<Vec<f64>> {
    let v: Vec<f64> = s
        .split(',')
        .map(|c| c.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("--point `{s}` is not X,Y or X,Y,Z"))?;
    anyhow::ensure!(
        v.iter().all(|x| x.is_finite()),
        "--point `{s}` holds a NaN or infinite number"
    );
    Ok(v)
}

pub fn probe(a: ProbeArgs) -> Result<()> {
    let loaded = Loaded::load(&a.field)?;
    let dim = loaded.dim();
    let points: Vec<Vec<f64>> = a
        .points
        .iter()
        .map(|s| parse_point(s))
        .collect::<Result<_>>()?;
    for (s, p) in a.points.iter().zip(&points) {
        anyhow::ensure!(
            p.len() == dim,
            "--point `{s}` has {} coordinates; the model is {dim}D",
            p.len()
        );
    }
    let fast = a.path == DerivativePath::Fast;
    if fast && !with_field!(&loaded, f => f.has_fast_path(), mesh => false) {
        bail!(
            "--path fast (forward-mode jets) is for checkpoints (decoders); use --path reference"
        );
    }
    let (describe, probes): (String, Vec<Probe>) = with_field!(&loaded, f => (f.describe(), idrag_field::probe_by(f, &f.theta0(), &points, fast)),
    mesh => {
        let Loaded::Mesh(m) = &loaded else { unreachable!() };
        let sd = |p: &[f64]| m.distance.signed_distance([p[0] as f32, p[1] as f32, p[2] as f32]) as f64;
        (format!("mesh `{}` (signed distance)", m.path.display()), idrag_field::probe_by_differences(3, &sd, &points, 1e-3))
    });
    // A NaN beside plausible numbers would look like a result.
    for p in &probes {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        let hessian_finite = p.hessian.iter().all(|r| finite(r));
        if !(p.value.is_finite() && finite(&p.gradient) && hessian_finite) {
            bail!(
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
    if a.json {
        let path = if matches!(loaded, Loaded::Mesh(_)) {
            "finite_differences"
        } else if fast {
            "fast"
        } else {
            "reference"
        };
        let v = serde_json::json!({"field": describe, "path": path, "points": probes});
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    println!("{describe}");
    for p in &probes {
        println!("at {:?}", p.point);
        println!("  value      {:.6}", p.value);
        println!(
            "  gradient   {:?}  (|∇f| = {:.6})",
            round(&p.gradient),
            p.gradient_norm
        );
        println!(
            "  hessian    {:?}",
            p.hessian.iter().map(|r| round(r)).collect::<Vec<_>>()
        );
        println!("  normal     {:?}", round(&p.normal));
        println!("  curvatures {:?}", round(&p.curvatures));
        if let Some(w) = &p.warning {
            println!("  warning    {w}");
        }
    }
    Ok(())
}

fn round(v: &[f64]) -> Vec<f64> {
    v.iter().map(|x| (x * 1e6).round() / 1e6).collect()
}

/// Reads an edit file and moves `loaded` to the state its `start` names.
fn read_spec(path: &Path, loaded: &mut Loaded) -> Result<EditSpec> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read edit file `{}`", path.display()))?;
    let spec =
        EditSpec::from_json(&text).with_context(|| format!("edit file `{}`", path.display()))?;
    if let Some(start) = &spec.start {
        loaded.apply_start(start, &format!("edit file `{}`", path.display()))?;
    }
    Ok(spec)
}

/// Runs an edit with a progress bar.
pub fn run_edit(loaded: &Loaded, spec: &EditSpec, baseline: bool) -> Result<EditResult> {
    let pb = bar(
        (spec.solver.iterations * spec.solver.steps) as u64,
        if baseline { "baseline" } else { "editing" },
    );
    let mut cb = |i: usize, _n: usize, e: f64| {
        if i.is_multiple_of(10) {
            pb.set_position(i as u64);
            pb.set_message(format!("E {e:.3e}"));
        }
    };
    let r = with_field!(loaded, f => idrag_drag::solve(f, spec, baseline, &mut cb),
        mesh => bail!("a mesh has no parameters to edit; edit a procedural model or a checkpoint"))?;
    pb.finish_and_clear();
    Ok(r)
}

/// An image of the field at θ with the edit's constraints drawn.
pub fn picture(
    loaded: &Loaded,
    theta: &[f64],
    edit: Option<&EditResult>,
    after: bool,
    size: u32,
) -> image::RgbImage {
    let sdf = loaded.sdf_at(theta);
    let cam = Camera::default();
    let mut img = idrag_render::picture(sdf.as_ref(), &cam, size, size);
    if let Some(e) = edit {
        let px = |p: &[f64]| -> Option<[f32; 2]> {
            if p.len() == 2 {
                Some(world_to_pixel([p[0] as f32, p[1] as f32], size, size, 1.0))
            } else {
                cam.project([p[0] as f32, p[1] as f32, p[2] as f32], size, size)
            }
        };
        let markers: Vec<Marker> = e
            .constraints
            .iter()
            .zip(&e.floating)
            .filter_map(|(c, x)| {
                let at = px(&c.source)?;
                Some(match c.kind {
                    Kind::Drag => Marker {
                        kind: MarkerKind::Drag,
                        at,
                        to: px(&c.target),
                    },
                    Kind::Pin => Marker {
                        kind: MarkerKind::Pin,
                        at,
                        to: None,
                    },
                    Kind::Floating => Marker {
                        kind: MarkerKind::Floating,
                        at,
                        to: if after { px(x) } else { None },
                    },
                })
            })
            .collect();
        draw_markers(&mut img, &markers);
    }
    img
}

pub(crate) fn save_png(img: &image::RgbImage, path: &Path) -> Result<()> {
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )?;
    idrag_sdf::write_atomic(path, &bytes)
        .with_context(|| format!("cannot write `{}`", path.display()))
}

pub(crate) fn save_json(v: &impl serde::Serialize, path: &Path) -> Result<()> {
    let text = serde_json::to_string_pretty(v)?;
    idrag_sdf::write_atomic(path, text.as_bytes())
        .with_context(|| format!("cannot write `{}`", path.display()))
}

/// Writes report.json, result.json, before.png, after.png and (3D) after.obj.
/// Returns the before and after images.
pub fn write_edit(
    loaded: &Loaded,
    r: &EditResult,
    dir: &Path,
    size: u32,
    mesh_res: usize,
) -> Result<(image::RgbImage, image::RgbImage)> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create `{}`", dir.display()))?;
    save_json(&r.report, &dir.join("report.json"))?;
    save_json(&loaded.result_json(&r.theta), &dir.join("result.json"))?;
    let before = picture(loaded, &r.report.theta0, Some(r), false, size);
    save_png(&before, &dir.join("before.png"))?;
    let after = picture(loaded, &r.theta, Some(r), true, size);
    save_png(&after, &dir.join("after.png"))?;
    if loaded.dim() == 3 {
        let sdf = loaded.sdf_at(&r.theta);
        let mesh = crate::gen_cmd::mesh_field(sdf.as_ref(), mesh_res)?;
        mesh.save_obj(&dir.join("after.obj"))
            .with_context(|| format!("cannot write `{}`", dir.display()))?;
    }
    Ok((before, after))
}

pub fn summary(name: &str, r: &EditResult) -> String {
    let res: Vec<String> = r
        .report
        .constraints
        .iter()
        .map(|c| match c.kind {
            Kind::Floating => format!("floating moved {:.4}", c.residual),
            k => format!("{k:?} |f(q)| {:.2e}", c.residual).to_lowercase(),
        })
        .collect();
    format!(
        "{name}: E {:.3e} -> {:.3e} in {} iterations ({:?}, {:.2} s); {}",
        r.report.energy_before,
        r.report.energy_after,
        r.report.iterations,
        r.report.stop_reason,
        r.report.seconds,
        res.join(", ")
    )
}

/// The edit's inputs (the field's files and the edit file), which `dir` must not replace.
fn refuse_overwriting_inputs(field: &FieldArgs, spec: &Path, outputs: &[PathBuf]) -> Result<()> {
    let mut inputs = field.input_files();
    inputs.push(spec.to_path_buf());
    crate::fields::refuse_overwriting(outputs, &inputs)
}

fn edit_outputs(dir: &Path) -> Vec<PathBuf> {
    crate::fields::EDIT_OUTPUTS
        .iter()
        .map(|n| dir.join(n))
        .collect()
}

pub fn edit(a: EditArgs) -> Result<()> {
    refuse_overwriting_inputs(&a.field, &a.spec, &edit_outputs(&a.out))?;
    let mut loaded = Loaded::load(&a.field)?;
    let spec = read_spec(&a.spec, &mut loaded)?;
    let r = run_edit(&loaded, &spec, a.baseline)?;
    for n in &r.report.notes {
        eprintln!("note: {n}");
    }
    write_edit(&loaded, &r, &a.out, a.size, a.resolution)?;
    println!(
        "{}",
        summary(if a.baseline { "baseline" } else { "edit" }, &r)
    );
    println!(
        "wrote {}/{{report.json, result.json, before.png, after.png}}",
        a.out.display()
    );
    Ok(())
}

/// Baseline and full method on one edit, and the side-by-side image.
pub fn compare_into(
    loaded: &Loaded,
    spec: &EditSpec,
    out: &Path,
    size: u32,
    mesh_res: usize,
) -> Result<(EditResult, EditResult)> {
    let base = run_edit(loaded, spec, true)?;
    let ours = run_edit(loaded, spec, false)?;
    let (_, base_after) = write_edit(loaded, &base, &out.join("baseline"), size, mesh_res)?;
    let (before, ours_after) = write_edit(loaded, &ours, &out.join("ours"), size, mesh_res)?;
    let panels = [
        (before, "before".to_string()),
        (
            base_after,
            format!("baseline: {}", terms_caption(spec, true)),
        ),
        (ours_after, format!("ours: {}", terms_caption(spec, false))),
    ];
    save_png(&idrag_render::captioned(&panels), &out.join("compare.png"))?;
    Ok((base, ours))
}

/// The terms of an edit file, for a caption: `level set + curvature (α -1) + tilt;
/// 1 pin, 1 floating` (the baseline: level set only).
pub fn terms_caption(spec: &EditSpec, baseline: bool) -> String {
    use idrag_drag::ConstraintSpec;
    let mut terms = vec!["level set".to_string()];
    if baseline {
        terms[0] += " only";
    } else {
        let all = || spec.constraints.iter().map(|c| c.terms());
        if all().any(|t| t.orientation.is_some_and(|w| w > 0.0)) {
            terms.push("orientation".into());
        }
        if all().any(|t| t.tilt.as_ref().is_some_and(|t| t.weight > 0.0)) {
            terms.push("tilt".into());
        }
        let curvature: Vec<f64> = all()
            .filter_map(|t| t.curvature.as_ref().filter(|c| c.weight() > 0.0))
            .map(|c| c.alpha())
            .collect();
        match curvature.first() {
            Some(a) if (a - 1.0).abs() > 1e-9 => terms.push(format!("curvature (α {a})")),
            Some(_) => terms.push("curvature".into()),
            None => {}
        }
    }
    let count = |pins: bool| {
        spec.constraints
            .iter()
            .filter(|c| match c {
                ConstraintSpec::Pin { .. } => pins,
                ConstraintSpec::Floating { .. } => !pins,
                ConstraintSpec::Drag { .. } => false,
            })
            .count()
    };
    let mut extras = Vec::new();
    for (n, name) in [(count(true), "pin"), (count(false), "floating")] {
        match n {
            0 => {}
            1 => extras.push(format!("1 {name}")),
            n => extras.push(format!("{n} {name}s")),
        }
    }
    let mut s = terms.join(" + ");
    if !extras.is_empty() {
        s += &format!("; {}", extras.join(", "));
    }
    s
}

pub fn compare(a: CompareArgs) -> Result<()> {
    let mut outputs = edit_outputs(&a.out.join("baseline"));
    outputs.extend(edit_outputs(&a.out.join("ours")));
    outputs.push(a.out.join("compare.png"));
    refuse_overwriting_inputs(&a.field, &a.spec, &outputs)?;
    let mut loaded = Loaded::load(&a.field)?;
    let spec = read_spec(&a.spec, &mut loaded)?;
    let (base, ours) = compare_into(&loaded, &spec, &a.out, a.size, a.resolution)?;
    println!("{}", summary("baseline", &base));
    println!("{}", summary("ours", &ours));
    println!(
        "wrote {} (before | baseline | ours) and baseline/, ours/",
        a.out.join("compare.png").display()
    );
    Ok(())
}

/// The first point where the field enters its inside from `from` along `dir`,
/// within `t ∈ [0, 2]`.
fn surface_hit(loaded: &Loaded, from: [f64; 2], dir: [f64; 2]) -> Option<Vec<f64>> {
    let sdf = loaded.sdf_at(&loaded.theta());
    let o = [from[0], from[1], 0.0];
    let t = first_entry(sdf.as_ref(), o, [dir[0], dir[1], 0.0], 0.0, 2.0, 400)?.interpolated();
    Some(vec![from[0] + t * dir[0], from[1] + t * dir[1]])
}

pub fn demo(a: DemoArgs) -> Result<()> {
    let t0 = std::time::Instant::now();
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create `{}`", a.out.display()))?;
    let glyph_args = |shape: usize| FieldArgs {
        model: a.glyphs.display().to_string(),
        param: vec![],
        params_file: None,
        shape: Some(shape),
        latent: None,
    };
    let glyphs = Loaded::load(&glyph_args(0)).with_context(|| {
        format!(
            "the demo needs the shipped glyph checkpoint `{}` (run it from the repository root)",
            a.glyphs.display()
        )
    })?;
    let hit = |from: [f64; 2], dir: [f64; 2], what: &str| {
        surface_hit(&glyphs, from, dir).with_context(|| format!("the glyph has no surface {what}"))
    };
    // Points of the letter found from the outside, so the demo fits any glyph.
    let right = hit([1.0, 0.0], [-1.0, 0.0], "to the right")?;
    let left = hit([-1.0, -0.35], [1.0, 0.0], "to the left of the bowl")?;
    let top = hit([right[0] - 0.05, 1.0], [0.0, -1.0], "above the stem")?;
    let p = |v: &[f64]| format!("[{:.5}, {:.5}]", v[0], v[1]);
    let solver = r#""solver": {"iterations": 600, "learning_rate": 0.003, "stop_tolerance": 1e-4, "stop_window": 50}"#;
    let edits = [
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
    for (name, what, json) in &edits {
        let spec = EditSpec::from_json(json).with_context(|| format!("demo edit {name}"))?;
        let dir = a.out.join(name);
        let (base, ours) = compare_into(&glyphs, &spec, &dir, 384, 128)?;
        save_json(&spec, &dir.join("edit.json"))?;
        println!("{name}: {what}");
        println!("  {}", summary("baseline", &base));
        println!("  {}", summary("ours", &ours));
    }
    // One 3D edit: raise a table's top. The shipped tables decoder when it is there
    // (checkpoints/tables), else the procedural table.
    let tables = Path::new("checkpoints/tables");
    let neural = tables.join("latest.json").is_file();
    let table = if neural {
        Loaded::load(&FieldArgs {
            model: tables.display().to_string(),
            param: vec![],
            params_file: None,
            shape: Some(0),
            latent: None,
        })?
    } else {
        Loaded::load(&FieldArgs {
            model: "table".into(),
            param: vec![],
            params_file: None,
            shape: None,
            latent: None,
        })?
    };
    let top_hit = {
        let sdf = table.sdf_at(&table.theta());
        // Down from y = 1 in steps of 0.002.
        let b = first_entry(
            sdf.as_ref(),
            [0.0, 1.0, 0.0],
            [0.0, -1.0, 0.0],
            0.0,
            1.998,
            999,
        )
        .context("the table has no top above its centre")?;
        1.0 - b.interpolated()
    };
    let spec3 = EditSpec::from_json(&format!(
        r#"{{"constraints": [{{"kind": "drag", "source": [0.0, {top_hit:.5}, 0.0], "target": [0.0, {:.5}, 0.0],
             "terms": {{"orientation": 0.01, "curvature": 0.01}}}}],
           "solver": {{"iterations": 300, "learning_rate": 0.005, "stop_tolerance": 1e-4, "stop_window": 30}}}}"#,
        top_hit + 0.04
    ))?;
    let dir = a.out.join("table-raise");
    let (base, ours) = compare_into(&table, &spec3, &dir, 384, 96)?;
    save_json(&spec3, &dir.join("edit.json"))?;
    println!(
        "table-raise: drag the centre of the table top up by 0.04 ({})",
        if neural {
            "shipped decoder checkpoints/tables, shape 0"
        } else {
            "procedural table"
        }
    );
    println!("  {}", summary("baseline", &base));
    println!("  {}", summary("ours", &ours));
    println!(
        "demo finished in {:.1} s; images and reports in {}/",
        t0.elapsed().as_secs_f64(),
        a.out.display()
    );
    Ok(())
}
