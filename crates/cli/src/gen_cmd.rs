//! `idrag gen`, `idrag mesh`, `idrag metrics`.

use crate::commands::{GenCommand, GenOutput, MeshArgs, MetricsArgs};
use crate::models::load_procedural;
use crate::progress::{bar, spinner};
use anyhow::{Context, Result};
use idrag_datasets::{GenerateOptions, Manifest};
use idrag_mesh::{
    AdaptiveStats, Mesh, MeshDistance, MeshOptions, MeshProgress, ZeroSet, chamfer,
    iou_from_inside, mesh_zero_set, normal_consistency, uniform_points,
};
use idrag_render::Sdf;
use std::time::Instant;

fn options(o: &GenOutput) -> GenerateOptions {
    GenerateOptions {
        out: o.out.clone(),
        samples: o.samples,
        seed: o.seed,
        resolution: o.resolution,
        command: std::env::args().collect::<Vec<_>>().join(" "),
    }
}

fn report(m: &Manifest, out: &std::path::Path, t: Instant, generated: usize) {
    let secs = t.elapsed().as_secs_f64();
    println!(
        "{} shapes in {} ({} new, {:.2} s per new shape); manifest: {}",
        m.shapes.len(),
        out.display(),
        generated,
        if generated > 0 {
            secs / generated as f64
        } else {
            0.0
        },
        out.join("manifest.json").display()
    );
}

pub fn gen_command(g: GenCommand) -> Result<()> {
    let t = Instant::now();
    let mut generated = 0usize;
    let mut pb: Option<indicatif::ProgressBar> = None;
    let mut progress = |done: usize, total: usize, name: &str, skipped: bool| {
        let b = pb.get_or_insert_with(|| bar(total as u64, "shapes"));
        b.set_position(done as u64);
        b.set_message(name.to_string());
        if !skipped {
            generated += 1;
        }
    };
    let (m, out) = match g {
        GenCommand::Table(a) => (
            run_family("table", a.count, &a.output, &mut progress)?,
            a.output.out,
        ),
        GenCommand::Vase(a) => (
            run_family("vase", a.count, &a.output, &mut progress)?,
            a.output.out,
        ),
        GenCommand::Glyph(a) => (
            run_family("glyph", a.count, &a.output, &mut progress)?,
            a.output.out,
        ),
        GenCommand::Model(a) => (
            run_family(&a.model, a.count, &a.output, &mut progress)?,
            a.output.out,
        ),
        GenCommand::Font(a) => {
            let m =
                idrag_datasets::generate_fonts(&a.fonts, a.ch, &options(&a.output), &mut progress)
                    .with_context(|| {
                        format!("generating font samples into `{}`", a.output.out.display())
                    })?;
            (m, a.output.out)
        }
        GenCommand::Mesh(a) => {
            let mut warn = |w: String| eprintln!("warning: {w}");
            let m = idrag_datasets::generate_meshes(
                &a.inputs,
                &options(&a.output),
                &mut progress,
                &mut warn,
            )
            .with_context(|| {
                format!("generating mesh samples into `{}`", a.output.out.display())
            })?;
            (m, a.output.out)
        }
    };
    if let Some(b) = pb.take() {
        b.finish_and_clear();
    }
    report(&m, &out, t, generated);
    Ok(())
}

fn run_family(
    model: &str,
    count: usize,
    o: &GenOutput,
    progress: idrag_datasets::Progress,
) -> Result<Manifest> {
    let m = load_procedural(model)?;
    idrag_datasets::generate_family(&m, count, &options(o), progress)
        .with_context(|| format!("generating `{model}` samples into `{}`", o.out.display()))
}

/// Meshes any field (adaptively): marching cubes (3D) or marching squares (2D, as OBJ
/// lines: segments stored as degenerate faces `[a, b, b]`).
pub fn mesh_field(sdf: &dyn Sdf, res: usize) -> Result<Mesh> {
    Ok(mesh_with(sdf, &MeshOptions::at(res))?.0)
}

/// [`mesh_field`] with explicit options, a spinner while it evaluates, and its stats.
pub fn mesh_with(sdf: &dyn Sdf, opts: &MeshOptions) -> Result<(Mesh, AdaptiveStats)> {
    let pb = spinner("meshing");
    let meshed = mesh_zero_set(sdf, opts, &mut |p: MeshProgress| {
        pb.set_message(format!(
            "meshing (level {}, {} points)",
            p.level, p.evaluated
        ));
        pb.tick();
    });
    pb.finish_and_clear();
    let meshed = meshed?;
    let mesh = match meshed.zero_set {
        ZeroSet::Surface(m) => m,
        ZeroSet::Contour(c) => Mesh {
            vertices: c.points.iter().map(|p| [p[0], p[1], 0.0]).collect(),
            faces: c.segments.iter().map(|s| [s[0], s[1], s[1]]).collect(),
            normals: None,
        },
    };
    Ok((mesh, meshed.stats))
}

/// Writes a 2D contour as OBJ `l` lines.
fn save_polyline(m: &Mesh, path: &std::path::Path) -> Result<()> {
    let mut s = String::from("# zero contour written by implicit-drag\n");
    for v in &m.vertices {
        s.push_str(&format!("v {} {} 0\n", v[0], v[1]));
    }
    for f in &m.faces {
        s.push_str(&format!("l {} {}\n", f[0] + 1, f[1] + 1));
    }
    idrag_sdf::write_atomic(path, s.as_bytes())
        .with_context(|| format!("cannot write `{}`", path.display()))
}

pub fn mesh(a: MeshArgs) -> Result<()> {
    crate::fields::refuse_overwriting(std::slice::from_ref(&a.out), &a.model.input_files())?;
    let loaded = crate::fields::Loaded::load(&a.model)?;
    let theta = crate::with_field!(&loaded, f => idrag_field::Field::theta0(f), mesh => Vec::new());
    let sdf = loaded.sdf_at(&theta);
    let t = Instant::now();
    let opts = MeshOptions {
        method: a.method.into(),
        ..MeshOptions::at(a.resolution)
    };
    let (m, stats) = mesh_with(sdf.as_ref(), &opts)?;
    let bound = match stats.bound {
        Some((l, source)) => format!(", slope bound {l:.3} ({source:?})"),
        None => String::new(),
    };
    let evaluated = format!(
        "{} of {} grid points evaluated{bound}",
        stats.evaluated, stats.dense_points
    );
    if loaded.dim() == 2 {
        save_polyline(&m, &a.out)?;
        println!(
            "wrote {} ({} segments, {:.2} s, {evaluated})",
            a.out.display(),
            m.faces.len(),
            t.elapsed().as_secs_f64()
        );
    } else {
        m.save_obj(&a.out)?;
        println!(
            "wrote {} ({} vertices, {} faces, watertight: {}, {:.2} s, {evaluated})",
            a.out.display(),
            m.vertices.len(),
            m.faces.len(),
            m.is_watertight(),
            t.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// Whether an OBJ file is a 2D contour (`l` elements and no faces).
fn is_contour(p: &std::path::Path) -> bool {
    std::fs::read_to_string(p).is_ok_and(|t| {
        let has = |k: &str| t.lines().any(|l| l.split_whitespace().next() == Some(k));
        has("l") && !has("f")
    })
}

/// 2D: Chamfer between the contours and the IoU of their inside regions.
fn contour_metrics(a: &MetricsArgs) -> Result<()> {
    let (ca, cb) = (
        idrag_mesh::Contours::load_obj(&a.a)?,
        idrag_mesh::Contours::load_obj(&a.b)?,
    );
    anyhow::ensure!(a.samples > 0, "--samples must be at least 1");
    let grid = (a.iou_points as f64).sqrt().max(16.0) as usize;
    let (c, iou) = idrag_mesh::contour_metrics(&ca, &cb, a.samples, grid);
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "a": a.a, "b": a.b, "dim": 2, "chamfer_l2": c.chamfer_l2, "chamfer_l1": c.chamfer_l1,
                "hausdorff": c.hausdorff, "iou": iou, "samples": a.samples, "iou_points": grid * grid,
            }))?
        );
    } else {
        println!("chamfer (mean squared distance)  {:.6e}", c.chamfer_l2);
        println!("chamfer (mean distance)          {:.6e}", c.chamfer_l1);
        println!("hausdorff (of the samples)       {:.6e}", c.hausdorff);
        println!("IoU of the inside regions        {:.6}", iou);
    }
    Ok(())
}

pub fn metrics(a: MetricsArgs) -> Result<()> {
    match (is_contour(&a.a), is_contour(&a.b)) {
        (true, true) => return contour_metrics(&a),
        (false, false) => {}
        _ => anyhow::bail!(
            "`{}` and `{}`: one is a 2D contour, the other a 3D mesh",
            a.a.display(),
            a.b.display()
        ),
    }
    let load = |p: &std::path::Path| -> Result<Mesh> {
        let (m, r) = Mesh::load_obj(p)?;
        if r.degenerate_faces + r.duplicate_faces > 0 {
            eprintln!(
                "warning: `{}`: skipped {} degenerate and {} duplicate faces",
                p.display(),
                r.degenerate_faces,
                r.duplicate_faces
            );
        }
        Ok(m)
    };
    let (ma, mb) = (load(&a.a)?, load(&a.b)?);
    anyhow::ensure!(a.samples > 0, "--samples must be at least 1");
    let c = chamfer(&ma, &mb, a.samples, a.seed);
    let nc = normal_consistency(&ma, &mb, a.samples, a.seed);
    // Volumetric IoU over random points in the union of both bounding boxes.
    let (la, ha) = ma.bounds().context("first mesh is empty")?;
    let (lb, hb) = mb.bounds().context("second mesh is empty")?;
    let lo = [0, 1, 2].map(|k| la[k].min(lb[k]));
    let hi = [0, 1, 2].map(|k| ha[k].max(hb[k]));
    let unit = uniform_points(a.iou_points, 1.0, a.seed);
    let pts: Vec<[f32; 3]> = unit
        .iter()
        .map(|u| [0, 1, 2].map(|k| lo[k] + (u[k] + 1.0) * 0.5 * (hi[k] - lo[k])))
        .collect();
    let (da, db) = (MeshDistance::new(&ma), MeshDistance::new(&mb));
    let ia: Vec<bool> = da.signed_distances(&pts).iter().map(|d| *d < 0.0).collect();
    let ib: Vec<bool> = db.signed_distances(&pts).iter().map(|d| *d < 0.0).collect();
    let iou = iou_from_inside(&ia, &ib);
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "a": a.a, "b": a.b, "chamfer_l2": c.chamfer_l2, "chamfer_l1": c.chamfer_l1,
                "hausdorff": c.hausdorff, "normal_consistency": nc, "iou": iou,
                "samples": a.samples, "iou_points": a.iou_points,
            }))?
        );
    } else {
        println!("chamfer (mean squared distance)  {:.6e}", c.chamfer_l2);
        println!("chamfer (mean distance)          {:.6e}", c.chamfer_l1);
        println!("hausdorff (of the samples)       {:.6e}", c.hausdorff);
        println!("normal consistency               {:.6}", nc);
        println!("volumetric IoU                   {:.6}", iou);
    }
    Ok(())
}
