//! `idrag gen`, `idrag mesh`, `idrag metrics`.

use crate::commands::{GenCommand, GenOutput, MeshArgs, MetricsArgs};
use crate::progress::{Bars, spinner};
use anyhow::{Context, Result};
use idrag_app::data::DatasetSource;
use idrag_datasets_gen::GenerateOptions;
use idrag_mesh::{Contours, MeshOptions, MeshProgress, Meshed, ZeroSet};
use std::time::Instant;

fn options(o: &GenOutput) -> GenerateOptions {
    GenerateOptions {
        out: o.out.clone(),
        samples: o.samples,
        seed: o.seed,
        resolution: o.resolution,
        command: recipe(std::env::args().skip(1)),
        shard: o.shard,
        add: o.add,
        stop: None,
    }
}

/// The gen command as the manifest records it: what makes the shapes, without where
/// they go (`--out`) or which part this run makes (`--shard`), so the parts of one run
/// and the run itself record the same.
fn recipe(args: impl Iterator<Item = String>) -> String {
    let mut kept = vec!["idrag".to_string()];
    let mut skip_value = false;
    for a in args {
        if std::mem::take(&mut skip_value) {
            continue;
        }
        match a.as_str() {
            "--out" | "--shard" => skip_value = true,
            s if s.starts_with("--out=") || s.starts_with("--shard=") => {}
            _ => kept.push(a),
        }
    }
    kept.join(" ")
}

pub fn gen_command(g: GenCommand) -> Result<()> {
    let t = Instant::now();
    let mut generated = 0usize;
    let mut bars = Bars::default();
    let mut progress = |done: usize, total: usize, name: &str, skipped: bool| {
        bars.at("shapes", done, total).set_message(name.to_string());
        generated += usize::from(!skipped);
    };
    let (source, output) = match g {
        GenCommand::Table(a) => (family("table", a.count), a.output),
        GenCommand::Vase(a) => (family("vase", a.count), a.output),
        GenCommand::Glyph(a) => (family("glyph", a.count), a.output),
        GenCommand::Model(a) => (family(&a.model, a.count), a.output),
        GenCommand::Font(a) => (
            DatasetSource::Fonts {
                fonts: a.fonts,
                character: a.ch,
            },
            a.output,
        ),
        GenCommand::Mesh(a) => (DatasetSource::Meshes { inputs: a.inputs }, a.output),
        GenCommand::Merge(a) => {
            let m = idrag_datasets_gen::merge(&a.parts, &a.out)
                .with_context(|| format!("merging into `{}`", a.out.display()))?;
            for note in &m.notes {
                eprintln!("note: {note}");
            }
            println!(
                "merged {} parts: {} shapes in {}",
                a.parts.len(),
                m.manifest.shapes.len(),
                a.out.display()
            );
            return Ok(());
        }
    };
    let m = idrag_app::data::generate(&source, &options(&output), &mut progress, &mut |w| {
        eprintln!("warning: {w}")
    })?;
    let out = output.out;
    drop(bars);
    // Seconds per shape made in this run (0 when all were there already).
    let per_shape = t.elapsed().as_secs_f64() / generated.max(1) as f64 * (generated.min(1) as f64);
    println!(
        "{} shapes in {} ({generated} new, {per_shape:.2} s per new shape); manifest: {}",
        m.shapes.len(),
        out.display(),
        out.join("manifest.json").display()
    );
    Ok(())
}

fn family(model: &str, count: usize) -> DatasetSource {
    DatasetSource::Family {
        model: model.into(),
        count,
    }
}

pub fn mesh(a: MeshArgs) -> Result<()> {
    let source = a.model.source();
    idrag_app::bundle::refuse_overwriting(std::slice::from_ref(&a.out), &source.input_files())?;
    let opened = idrag_app::open(&source)?;
    let sdf = opened.sdf();
    let t = Instant::now();
    let opts = MeshOptions {
        method: a.method.into(),
        ..MeshOptions::at(a.resolution)
    };
    let pb = spinner("meshing");
    let meshed = idrag_mesh::mesh_zero_set(sdf.as_ref(), &opts, &mut |p: MeshProgress| {
        pb.set_message(format!(
            "meshing (level {}, {} points)",
            p.level, p.evaluated
        ));
        pb.tick();
    });
    pb.finish_and_clear();
    let Meshed { zero_set, stats } = meshed?;
    let bound = match stats.bound {
        Some(b) if b.widened > 0 => format!(
            ", slope bound {:.3} ({:?}, widened {} times where cells were steeper)",
            b.slope, b.source, b.widened
        ),
        Some(b) => format!(", slope bound {:.3} ({:?})", b.slope, b.source),
        None => String::new(),
    };
    let fallback = if stats.dense && stats.bound.is_some() {
        " (the bound skipped too little: the dense grid was sampled)"
    } else {
        ""
    };
    let evaluated = format!(
        "{} of {} grid points evaluated{bound}{fallback}",
        stats.evaluated, stats.dense_points
    );
    let secs = t.elapsed().as_secs_f64();
    match zero_set {
        ZeroSet::Contour(c) => {
            let c = Contours::from(c);
            c.save_obj(&a.out)?;
            println!(
                "wrote {} ({} segments, {secs:.2} s, {evaluated})",
                a.out.display(),
                c.segments.len()
            );
        }
        ZeroSet::Surface(m) => {
            let holes = m.open_edges_inside(opts.grid.extent);
            if holes > 0 {
                eprintln!(
                    "warning: the mesh has {holes} open edges inside the domain, where the field's surface is closed: the mesher missed part of it; `--method dense` evaluates every grid point"
                );
            }
            m.save_obj(&a.out)?;
            // Marching cubes makes zero-area triangles where the surface passes
            // through a grid point; they close the mesh, and `metrics` drops them.
            let slivers = m.clone().cleaned().1.degenerate_faces;
            let closed = match (m.is_watertight(), slivers) {
                (false, _) => "open".to_string(),
                (true, 0) => "watertight".to_string(),
                (true, n) => format!(
                    "watertight with {} (which `idrag metrics` skips)",
                    idrag_limits::count(n, "zero-area face")
                ),
            };
            println!(
                "wrote {} ({} vertices, {} faces, {closed}, {secs:.2} s, {evaluated})",
                a.out.display(),
                m.vertices.len(),
                m.faces.len(),
            );
        }
    }
    Ok(())
}

pub fn metrics(a: MetricsArgs) -> Result<()> {
    let o = idrag_app::metrics::MetricsOptions {
        a: a.a,
        b: a.b,
        samples: a.samples,
        iou_points: a.iou_points,
        seed: a.seed,
    };
    let v = idrag_app::metrics::compare_files(&o, &mut |w| eprintln!("warning: {w}"))?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    let g = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    println!("chamfer (mean squared distance)  {:.6e}", g("chamfer_l2"));
    println!("chamfer (mean distance)          {:.6e}", g("chamfer_l1"));
    println!("hausdorff (of the samples)       {:.6e}", g("hausdorff"));
    if v["dim"] == 2 {
        println!("IoU of the inside regions        {:.6}", g("iou"));
    } else {
        println!(
            "normal consistency               {:.6}",
            g("normal_consistency")
        );
        println!("volumetric IoU                   {:.6}", g("iou"));
    }
    Ok(())
}
