//! `idrag probe`, `idrag edit`, `idrag compare` and `idrag demo`.

use crate::choices::ProbePath;
use crate::commands::{within, within_u32};
use crate::fields::FieldArgs;
use crate::progress::edit_progress;
use anyhow::Result;
use clap::Args;
use idrag_app::bundle::{
    self, BundleOptions, edit_outputs, read_spec, refuse_overwriting, summary,
};
use idrag_app::demo::DemoOptions;
use idrag_drag::{Method, SolveOptions};
use idrag_limits::{GRID_RESOLUTION, IMAGE_SIZE};
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct ProbeArgs {
    #[command(flatten)]
    pub field: FieldArgs,
    /// A point X,Y or X,Y,Z (repeatable).
    #[arg(long = "point", required = true, allow_hyphen_values = true)]
    pub points: Vec<String>,
    #[arg(long, value_enum, default_value_t = ProbePath::Reference)]
    pub path: ProbePath,
    /// Print JSON (schema in docs/edit-files.md).
    #[arg(long)]
    pub json: bool,
}

/// The model and the edit file of an edit or a comparison.
#[derive(Args, Debug)]
pub struct EditInput {
    #[command(flatten)]
    pub field: FieldArgs,
    /// The edit file (JSON; schema in docs/edit-files.md), or the name of a shipped example
    /// as `idrag examples` lists it (`circle-grow`, `fig1-flower-close`).
    #[arg(long)]
    pub spec: PathBuf,
}

#[derive(Args, Debug)]
pub struct EditArgs {
    #[command(flatten)]
    pub input: EditInput,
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
    pub input: EditInput,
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

pub fn probe(a: ProbeArgs) -> Result<()> {
    let opened = idrag_app::open(&a.field.source())?;
    let report = idrag_app::probe::probe(&opened, &a.points, a.path.into())?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    println!("{}", report.field);
    for p in &report.points {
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

/// The edit's inputs (the model's files and the edit file), which the outputs must
/// not replace.
fn refuse_overwriting_inputs(input: &EditInput, outputs: &[PathBuf]) -> Result<()> {
    let mut inputs = input.field.source().input_files();
    inputs.push(input.spec.clone());
    Ok(refuse_overwriting(outputs, &inputs)?)
}

pub fn edit(a: EditArgs) -> Result<()> {
    refuse_overwriting_inputs(&a.input, &edit_outputs(&a.out))?;
    let mut model = idrag_app::open_editable(&a.input.field.source())?;
    let spec = read_spec(&a.input.spec, &mut model)?;
    let name = if a.baseline { "baseline" } else { "editing" };
    let mut progress = edit_progress();
    let options = SolveOptions {
        method: Method::baseline_if(a.baseline),
        progress: Some(&mut |i, n, e| progress(name, i, n, e)),
        cancel: None,
    };
    let edited = bundle::run_edit(&model, &spec, options)?;
    // The solve's bar goes; the pictures and the mesh are a stage of their own.
    drop(progress);
    let opts = BundleOptions {
        size: a.size,
        mesh_resolution: a.resolution,
    };
    let obj = if model.dim() == 3 { ", after.obj" } else { "" };
    let drawing = crate::progress::spinner(&format!("drawing before.png, after.png{obj}"));
    bundle::write_edit(&model, &edited, &a.out, opts)?;
    drawing.finish_and_clear();
    let r = edited.result;
    println!(
        "{}",
        summary(if a.baseline { "baseline" } else { "edit" }, &r)
    );
    println!(
        "wrote {}/{{report.json, result.json, before.png, after.png{obj}}}",
        a.out.display()
    );
    Ok(())
}

pub fn compare(a: CompareArgs) -> Result<()> {
    let mut outputs = edit_outputs(&a.out.join("baseline"));
    outputs.extend(edit_outputs(&a.out.join("ours")));
    outputs.push(a.out.join("compare.png"));
    refuse_overwriting_inputs(&a.input, &outputs)?;
    let mut model = idrag_app::open_editable(&a.input.field.source())?;
    let spec = read_spec(&a.input.spec, &mut model)?;
    let opts = BundleOptions {
        size: a.size,
        mesh_resolution: a.resolution,
    };
    let c = bundle::compare_into(&model, &spec, &a.out, opts, &mut edit_progress())?;
    println!("{}", summary("baseline", &c.baseline));
    println!("{}", summary("ours", &c.ours));
    println!(
        "wrote {} (before | baseline | ours) and baseline/, ours/",
        a.out.join("compare.png").display()
    );
    Ok(())
}

pub fn demo(a: DemoArgs) -> Result<()> {
    let t0 = std::time::Instant::now();
    let o = DemoOptions {
        out: a.out.clone(),
        glyphs: a.glyphs,
        ..Default::default()
    };
    let mut progress = edit_progress();
    idrag_app::demo::run_demo(
        &o,
        &mut |_, method, i, n, e| progress(method, i, n, e),
        &mut |d| {
            println!("{}: {}", d.name, d.what);
            println!("  {}", summary("baseline", &d.comparison.baseline));
            println!("  {}", summary("ours", &d.comparison.ours));
        },
    )?;
    println!(
        "demo finished in {:.1} s; images and reports in {}/",
        t0.elapsed().as_secs_f64(),
        a.out.display()
    );
    Ok(())
}
