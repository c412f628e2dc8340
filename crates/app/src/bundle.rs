//! The edit bundle: what `idrag edit` (and compare, examples, the demo) writes for an
//! edit — `report.json`, `result.json`, `before.png`, `after.png` and, in 3D,
//! `after.obj` — and the side-by-side comparison of the baseline and the full method.

use crate::whole::Edited;
use crate::{Context, Editable, Result, invalid, refuse};
use idrag_drag::{ConstraintSpec, EditResult, EditSpec, Kind, Method, SolveOptions};
use idrag_mesh::{MeshOptions, ZeroSet};
use idrag_render::{Camera, Marker, MarkerKind, draw_markers, world_to_pixel};
use std::path::{Path, PathBuf};

/// The files an edit writes into its output directory.
pub const EDIT_OUTPUTS: [&str; 5] = [
    "report.json",
    "result.json",
    "before.png",
    "after.png",
    "after.obj",
];

/// The paths of [`EDIT_OUTPUTS`] in `dir`.
pub fn edit_outputs(dir: &Path) -> Vec<PathBuf> {
    EDIT_OUTPUTS.iter().map(|n| dir.join(n)).collect()
}

/// Refuses to run when one of `outputs` is one of `inputs` (through any path or link):
/// writing it would destroy what the command reads.
pub fn refuse_overwriting(outputs: &[PathBuf], inputs: &[PathBuf]) -> Result<()> {
    for o in outputs {
        if let Some(i) = inputs.iter().find(|i| idrag_files::same_file(o, i)) {
            return invalid!(
                "the output `{}` is the input `{}`: writing it would destroy it; choose another output",
                o.display(),
                i.display()
            );
        }
    }
    Ok(())
}

/// The regular files of a directory and its subdirectories (a checkpoint's), without
/// following links out of it; a plain file is itself.
pub fn files_of(path: &Path) -> Vec<PathBuf> {
    fn walk(dir: &Path, depth: usize, out: &mut Vec<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            let Ok(kind) = e.file_type() else { continue };
            if kind.is_file() {
                out.push(e.path());
            } else if kind.is_dir() && depth > 0 {
                walk(&e.path(), depth - 1, out);
            }
        }
    }
    let mut out = Vec::new();
    if path.is_file() {
        out.push(path.to_path_buf());
    } else {
        walk(path, 2, &mut out);
    }
    out
}

/// How the images and the mesh of a bundle are made.
#[derive(Clone, Copy, Debug)]
pub struct BundleOptions {
    /// Image side in pixels.
    pub size: u32,
    /// Marching-cubes resolution of `after.obj` (3D).
    pub mesh_resolution: usize,
}

impl Default for BundleOptions {
    fn default() -> Self {
        BundleOptions {
            size: 512,
            mesh_resolution: 128,
        }
    }
}

/// Reads an edit file and moves `model` to the state its `start` names.
pub fn read_spec(path: &Path, model: &mut Editable) -> Result<EditSpec> {
    let (text, what) = spec_text(path)?;
    parse_spec(&text, &what, model)
}

/// An edit file's text parsed, and `model` moved to the state it starts from;
/// messages name the file as `what`.
pub fn parse_spec(text: &str, what: &str, model: &mut Editable) -> Result<EditSpec> {
    let spec = EditSpec::from_json(text).with_context(|| what.to_string())?;
    if let Some(start) = &spec.start {
        model.apply_start(start, what)?;
    }
    Ok(spec)
}

/// An edit file's text and how messages name it: the file at `path`, or, when no
/// file is there (nothing, or a directory such as the `--out NAME` of an earlier
/// run), the shipped example of that name (`idrag examples`).
pub fn spec_text(path: &Path) -> Result<(String, String)> {
    if !path.is_file() {
        if let Some(e) = path.to_str().and_then(crate::examples::example) {
            return Ok((e.spec.text.to_string(), e.what()));
        }
        let hint = path
            .file_stem()
            .and_then(|s| s.to_str())
            .and_then(crate::examples::example)
            .map_or(String::new(), |e| {
                format!("; the shipped example of that name is `{}`", e.name())
            });
        if path.symlink_metadata().is_err() {
            return refuse!(
                "spec",
                "`{}`: no edit file and no shipped example of that name (`idrag examples` lists them){hint}",
                path.display()
            );
        }
    }
    let text = idrag_files::read_text(path)
        .with_context(|| format!("cannot read edit file `{}`", path.display()))?;
    Ok((text, format!("edit file `{}`", path.display())))
}

/// Runs an edit: `options` carry the method, who is told of each iteration
/// (iteration, of, E) and the flag that stops it.
pub fn run_edit(model: &Editable, spec: &EditSpec, options: SolveOptions) -> Result<Edited> {
    crate::whole::solve(model, spec, options)
}

/// An image of the model at θ with the edit's constraints drawn (`after`: floating
/// points where they ended).
pub fn picture(
    model: &Editable,
    theta: &[f64],
    edit: Option<&EditResult>,
    after: bool,
    size: u32,
) -> image::RgbImage {
    let sdf = model.sdf_at(theta);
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
                let (kind, to) = match c.kind {
                    Kind::Drag => (MarkerKind::Drag, px(&c.target)),
                    Kind::Pin => (MarkerKind::Pin, None),
                    Kind::Floating => (MarkerKind::Floating, if after { px(x) } else { None }),
                };
                Some(Marker { kind, at, to })
            })
            .collect();
        draw_markers(&mut img, &markers);
    }
    img
}

/// A picture as PNG bytes.
pub fn png_bytes(img: &image::RgbImage) -> Result<Vec<u8>> {
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .context("encoding the picture as PNG")?;
    Ok(bytes)
}

/// Writes a PNG atomically.
pub fn save_png(img: &image::RgbImage, path: &Path) -> Result<()> {
    let bytes = png_bytes(img).with_context(|| format!("cannot encode `{}`", path.display()))?;
    idrag_files::write_atomic(path, &bytes)
        .with_context(|| format!("cannot write `{}`", path.display()))
}

/// Writes pretty JSON atomically.
pub fn save_json(v: &impl serde::Serialize, path: &Path) -> Result<()> {
    let text = serde_json::to_string_pretty(v)
        .with_context(|| format!("cannot encode `{}`", path.display()))?;
    idrag_files::write_atomic(path, text.as_bytes())
        .with_context(|| format!("cannot write `{}`", path.display()))
}

/// Writes the bundle of edit `r` into `dir`; returns the before and after images.
pub fn write_edit(
    model: &Editable,
    edited: &Edited,
    dir: &Path,
    o: BundleOptions,
) -> Result<(image::RgbImage, image::RgbImage)> {
    let r = &edited.result;
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create `{}`", dir.display()))?;
    // Every file is made in a staging directory first and moved into `dir` only when
    // all are made: a failure (a full disk, a mesh error) leaves the old bundle whole.
    let staging = Staging::new(dir)?;
    let at = |name: &str| staging.0.join(name);
    save_json(&r.report, &at("report.json"))?;
    model.result_file(&r.theta).write(&at("result.json"))?;
    let before = picture(model, &r.report.theta0, Some(r), false, o.size);
    save_png(&before, &at("before.png"))?;
    let after = picture(model, &r.theta, Some(r), true, o.size);
    save_png(&after, &at("after.png"))?;
    if model.dim() == 3 {
        edited
            .surface(model, o.mesh_resolution)?
            .save_obj(&at("after.obj"))?;
    }
    staging.commit(dir)?;
    Ok((before, after))
}

/// A bundle's files before they are moved into place: `DIR/.bundle.tmpPID/`, removed
/// when dropped (after a failure; a killed run's is swept by the next write there).
pub(crate) struct Staging(pub(crate) PathBuf);

impl Staging {
    pub(crate) fn new(dir: &Path) -> Result<Staging> {
        idrag_files::sweep_temporaries(dir);
        let path = dir.join(format!(
            ".bundle{}{}",
            idrag_files::TEMP_MARK,
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&path);
        std::fs::create_dir(&path)
            .with_context(|| format!("cannot create `{}`", path.display()))?;
        Ok(Staging(path))
    }

    /// Moves every staged file over its namesake in `dir` (or the file a link there
    /// names).
    fn commit(self, dir: &Path) -> Result<()> {
        let entries = std::fs::read_dir(&self.0)
            .with_context(|| format!("cannot read `{}`", self.0.display()))?;
        for e in entries.flatten() {
            let target = idrag_files::writable_target(&dir.join(e.file_name()))
                .with_context(|| format!("cannot write into `{}`", dir.display()))?;
            std::fs::rename(e.path(), &target).with_context(|| {
                format!("cannot move the new `{}` into place", target.display())
            })?;
        }
        Ok(())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The triangle mesh of a 3D field's zero set (the adaptive mesher at `resolution`).
pub fn surface(sdf: &dyn idrag_sdf::Sdf, resolution: usize) -> Result<idrag_mesh::Mesh> {
    let meshed = idrag_mesh::mesh_zero_set(sdf, &MeshOptions::at(resolution), &mut |_| {})?;
    match meshed.zero_set {
        ZeroSet::Surface(mesh) => Ok(mesh),
        ZeroSet::Contour(_) => {
            invalid!("a 2D field has no surface mesh (its zero set is a contour)")
        }
    }
}

/// One line about an edit: energies, iterations, why it stopped, each constraint's
/// residual.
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
    let notes: String = r
        .report
        .notes
        .iter()
        .map(|n| format!("\n  note: {n}"))
        .collect();
    format!(
        "{name}: E {:.3e} -> {:.3e} in {} ({:?}, {:.2} s); {}{notes}",
        r.report.energy_before,
        r.report.energy_after,
        idrag_limits::count(r.report.iterations, "iteration"),
        r.report.stop_reason,
        r.report.seconds,
        res.join(", ")
    )
}

/// Both edits of a comparison.
pub struct Comparison {
    pub baseline: EditResult,
    pub ours: EditResult,
}

/// The baseline and the full method on one edit, their bundles in `out/baseline` and
/// `out/ours`, and `out/compare.png` (before | baseline | ours, captioned).
/// `progress` gets (`"baseline"` or `"ours"`, iteration, of, E).
pub fn compare_into(
    model: &Editable,
    spec: &EditSpec,
    out: &Path,
    o: BundleOptions,
    progress: &mut dyn FnMut(&str, usize, usize, f64),
) -> Result<Comparison> {
    let mut run = |method, name| {
        let options = SolveOptions {
            method,
            progress: Some(&mut |i, n, e| progress(name, i, n, e)),
            cancel: None,
        };
        run_edit(model, spec, options)
    };
    let baseline = run(Method::Baseline, "baseline")?;
    let ours = run(Method::Full, "ours")?;
    let (_, base_after) = write_edit(model, &baseline, &out.join("baseline"), o)?;
    let (before, ours_after) = write_edit(model, &ours, &out.join("ours"), o)?;
    let (baseline, ours) = (baseline.result, ours.result);
    // Each caption says what ran: the terms, the optimiser (with its step's metric
    // when it is not the default) and its iterations.
    let ran = |e: &EditResult| {
        let method = match e.report.method {
            "adam" => "Adam".to_string(),
            _ => match &e.report.metric {
                Some(m) if *m != idrag_drag::StepMetric::DEFAULT.name() => {
                    format!("LM, {m} metric")
                }
                _ => "LM".to_string(),
            },
        };
        format!("{method}, {} it", e.report.iterations)
    };
    let panels = [
        (before, "before".to_string()),
        (
            base_after,
            format!(
                "baseline ({}): {}",
                ran(&baseline),
                terms_caption(spec, true)
            ),
        ),
        (
            ours_after,
            format!("ours ({}): {}", ran(&ours), terms_caption(spec, false)),
        ),
    ];
    save_png(&idrag_render::captioned(&panels), &out.join("compare.png"))?;
    Ok(Comparison { baseline, ours })
}

/// The terms of an edit file, for a caption: `level set + curvature (α -1) + tilt;
/// 1 pin, 1 floating` (the baseline: level set only).
pub fn terms_caption(spec: &EditSpec, baseline: bool) -> String {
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
        let curvature: Vec<idrag_drag::Alpha> = all()
            .filter_map(|t| t.curvature.as_ref().filter(|c| c.weight() > 0.0))
            .map(|c| c.alpha())
            .collect();
        match curvature.first() {
            Some(a) if *a != idrag_drag::Alpha::default() => {
                terms.push(format!("curvature ({})", a.describe()))
            }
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
