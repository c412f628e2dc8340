//! Whole datasets: N random shapes of a family, one shape per font, one per mesh.
//! Each shape's `.npz` is written atomically and the manifest after it, so a killed
//! run keeps every finished shape and a rerun skips them.

use crate::GenerateError;
use crate::font::{font_files, load_glyph};
use crate::procedural::ProceduralSource;
use crate::sampling::{DistanceSource, MeshSource, SampleConfig, sample};
use idrag_dataset::write_npz;
use idrag_dataset::{Manifest, Normalisation, ShapeEntry};
use idrag_mesh::Mesh;
use rand::{SeedableRng, rngs::StdRng};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Settings shared by the generators.
#[derive(Clone, Debug)]
pub struct GenerateOptions {
    pub out: PathBuf,
    pub samples: usize,
    pub seed: u64,
    /// Marching-cubes resolution for re-distancing procedural 3D shapes (2D: 4×).
    pub resolution: usize,
    /// Recorded in the manifest.
    pub command: String,
    /// Which part of the shapes to make (`Shard::WHOLE`: all).
    pub shard: crate::Shard,
    /// Add the shapes to a dataset of another family in `out` (else refused).
    pub add: bool,
    /// Read before each shape: once set, the run saves the manifest of the shapes
    /// made so far and returns; a rerun resumes it.
    pub stop: Option<Arc<AtomicBool>>,
}

impl GenerateOptions {
    fn stopped(&self) -> bool {
        self.stop
            .as_ref()
            .is_some_and(|s| s.load(Ordering::Relaxed))
    }
}

impl Default for GenerateOptions {
    fn default() -> Self {
        GenerateOptions {
            out: PathBuf::from("data"),
            samples: 500_000,
            seed: 0,
            resolution: crate::DEFAULT_RESOLUTION,
            command: String::new(),
            shard: crate::Shard::WHOLE,
            add: false,
            stop: None,
        }
    }
}

/// Called after each shape: (done, total, name, skipped because already complete).
pub type Progress<'a> = &'a mut dyn FnMut(usize, usize, &str, bool);

/// The manifest a run writes into `opts.out`: the one there when it is a run of the
/// same settings drawing from the same `family` (a resume), else a new one.
fn prepare(
    opts: &GenerateOptions,
    dim: u8,
    total: usize,
    family: &str,
) -> Result<Manifest, GenerateError> {
    let limit = |l: idrag_limits::Limit, what: &str, v: usize| {
        l.check(what, v).map_err(GenerateError::from)
    };
    limit(idrag_limits::GEN_SAMPLES, "samples", opts.samples)?;
    limit(idrag_limits::GRID_RESOLUTION, "resolution", opts.resolution)?;
    std::fs::create_dir_all(&opts.out).map_err(|e| GenerateError::io(&opts.out, e))?;
    // Probe that the directory is writable before any work.
    idrag_files::probe_writable(&opts.out).map_err(|e| GenerateError::io(&opts.out, e))?;
    let shard = (!opts.shard.is_whole()).then_some(opts.shard);
    if opts.out.join("manifest.json").exists() {
        let m = Manifest::load(&opts.out)?;
        if m.shard != shard {
            let part = |s: Option<crate::Shard>| {
                s.map_or("the whole dataset".into(), |s| format!("part {s}"))
            };
            return Err(GenerateError::manifest(
                &opts.out.join("manifest.json"),
                format!(
                    "the directory holds {}, not {}; use another output directory",
                    part(m.shard),
                    part(shard)
                ),
            ));
        }
        // Manifests written before the family was recorded: their first shape's.
        let theirs = m
            .family
            .clone()
            .or_else(|| m.shapes.first().map(|e| e.family.clone()));
        if let Some(theirs) = theirs.filter(|t| t != family && !opts.add) {
            return Err(GenerateError::manifest(
                &opts.out.join("manifest.json"),
                format!(
                    "the directory holds shapes of `{theirs}`, not `{family}`; use another output directory, or add `{family}` shapes to it (`add`)"
                ),
            ));
        }
        if m.dim != dim || m.samples_per_shape != opts.samples || m.seed != opts.seed {
            return Err(GenerateError::manifest(
                &opts.out.join("manifest.json"),
                format!(
                    "the directory holds a {}D dataset with {} samples per shape and seed {}; \
                     use another --out or the same settings to resume",
                    m.dim, m.samples_per_shape, m.seed
                ),
            ));
        }
        return Ok(m);
    }
    let mut m = Manifest::new(dim, opts.samples, opts.seed, &opts.command);
    m.family = Some(family.to_string());
    m.shard = shard;
    m.total = shard.map(|_| total);
    Ok(m)
}

/// Whether a shape is already complete: listed, with its sample file present, whole
/// and of samples ([`Manifest::verified_file`], the check a merge and a training
/// make), so that a rerun remakes any file they would refuse.
fn complete(m: &Manifest, dir: &Path, name: &str) -> bool {
    m.find(name)
        .is_some_and(|e| m.verified_file(dir, e).is_ok())
}

fn write_shape(
    manifest: &mut Manifest,
    opts: &GenerateOptions,
    mut entry: ShapeEntry,
    source: &dyn DistanceSource,
    seed: u64,
) -> Result<(), GenerateError> {
    let cfg = SampleConfig {
        samples: opts.samples,
        seed,
        ..Default::default()
    };
    let s = sample(source, &cfg);
    if s.neg.shape[0] == 0 || s.pos.shape[0] == 0 {
        return Err(GenerateError::Invalid(format!(
            "`{}`: no sample is {} the shape ({} outside, {} inside): is it a closed surface?",
            entry.source.as_deref().unwrap_or(&entry.name),
            if s.neg.shape[0] == 0 {
                "inside"
            } else {
                "outside"
            },
            s.pos.shape[0],
            s.neg.shape[0]
        )));
    }
    entry.file = format!("{}.npz", entry.name);
    entry.pos = s.pos.shape[0];
    entry.neg = s.neg.shape[0];
    entry.surface_points = s.surface;
    entry.uniform = s.uniform;
    entry.crc32 = Some(write_npz(
        &opts.out.join(&entry.file),
        &[("pos", &s.pos), ("neg", &s.neg)],
    )?);
    if !manifest.recipe().any(|c| c == opts.command) {
        manifest.added_by.push(opts.command.clone());
    }
    manifest.shapes.retain(|e| e.name != entry.name);
    manifest.shapes.push(entry);
    Ok(manifest.save(&opts.out)?)
}

/// A per-shape seed derived from the run's seed, so shapes are independent of order.
fn shape_seed(seed: u64, i: usize) -> u64 {
    seed.wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(i as u64 * 0xD1B5_4A32_D192_ED03 + 1)
}

/// `count` shapes of a built-in family (or any model) with uniformly random parameters.
pub fn generate_family(
    model: &idrag_shape::Model,
    count: usize,
    opts: &GenerateOptions,
    progress: Progress,
) -> Result<Manifest, GenerateError> {
    idrag_limits::GEN_COUNT.check("count", count)?;
    let mut manifest = prepare(opts, model.dim, count, &model.name)?;
    let builtin =
        idrag_shape::families::builtin(&model.name).is_ok_and(|b| b.to_json() == model.to_json());
    let json =
        (!builtin).then(|| serde_json::from_str(&model.to_json()).expect("a model's JSON parses"));
    if !manifest.shapes.is_empty() && manifest.model != json {
        return Err(GenerateError::manifest(
            &opts.out.join("manifest.json"),
            format!(
                "the directory holds shapes of another `{}` model (a different model file, or the built-in one); use another output directory",
                model.name
            ),
        ));
    }
    manifest.model = json;
    let part = opts.shard.range(count);
    let (first, todo) = (part.start, part.len());
    for i in part {
        if opts.stopped() {
            break;
        }
        let name = format!("{}_{i:04}", model.name);
        if complete(&manifest, &opts.out, &name) {
            progress(i + 1 - first, todo, &name, true);
            continue;
        }
        let mut rng = StdRng::seed_from_u64(shape_seed(opts.seed, i));
        let theta = model.sample(&mut rng);
        let src = ProceduralSource::new(model, &theta, opts.resolution)?;
        let params: BTreeMap<String, f64> = model
            .params
            .iter()
            .map(|p| p.name.clone())
            .zip(theta.iter().copied())
            .collect();
        let entry = ShapeEntry {
            params,
            ..ShapeEntry::new(&name, &model.name)
        };
        write_shape(
            &mut manifest,
            opts,
            entry,
            &src,
            shape_seed(opts.seed, i) ^ 0x5555,
        )?;
        progress(i + 1 - first, todo, &name, false);
    }
    // Also when the part is empty or every shape was there: an empty part merges.
    manifest.save(&opts.out)?;
    Ok(manifest)
}

fn stem(p: &Path) -> String {
    p.file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_else(|| "shape".into())
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// One shape per font file under `fonts` (or the files given), the glyph of `ch`.
pub fn generate_fonts(
    fonts: &Path,
    ch: char,
    opts: &GenerateOptions,
    progress: Progress,
) -> Result<Manifest, GenerateError> {
    let files = if fonts.is_file() {
        vec![fonts.to_path_buf()]
    } else {
        font_files(fonts)?
    };
    if files.is_empty() {
        return Err(GenerateError::Font {
            path: fonts.into(),
            message: "no .ttf or .otf files found".into(),
        });
    }
    // Read every glyph first: a bad font is reported before any file is written.
    let outlines: Vec<_> = files
        .iter()
        .map(|f| load_glyph(f, ch))
        .collect::<Result<_, _>>()?;
    let mut manifest = prepare(opts, 2, files.len(), "font")?;
    let part = opts.shard.range(files.len());
    let (first, todo) = (part.start, part.len());
    for (i, (file, outline)) in files.iter().zip(&outlines).enumerate() {
        if opts.stopped() {
            break;
        }
        if !part.contains(&i) {
            continue;
        }
        let name = format!("font_{}", stem(file));
        if complete(&manifest, &opts.out, &name) {
            progress(i + 1 - first, todo, &name, true);
            continue;
        }
        let entry = ShapeEntry {
            source: Some(file.display().to_string()),
            character: Some(ch),
            normalisation: Some(Normalisation {
                centre: outline.centre.to_vec(),
                scale: outline.scale,
            }),
            ..ShapeEntry::new(&name, "font")
        };
        write_shape(
            &mut manifest,
            opts,
            entry,
            outline,
            shape_seed(opts.seed, i),
        )?;
        progress(i + 1 - first, todo, &name, false);
    }
    // Also when the part is empty or every shape was there: an empty part merges.
    manifest.save(&opts.out)?;
    Ok(manifest)
}

/// One shape per OBJ file (a directory stands for the OBJ files in it).
pub fn generate_meshes(
    inputs: &[PathBuf],
    opts: &GenerateOptions,
    progress: Progress,
    warn: &mut dyn FnMut(String),
) -> Result<Manifest, GenerateError> {
    let mut files = Vec::new();
    for p in inputs {
        if p.is_dir() {
            let mut v: Vec<PathBuf> = std::fs::read_dir(p)
                .map_err(|e| GenerateError::io(p, e))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| f.extension().is_some_and(|x| x.eq_ignore_ascii_case("obj")))
                .collect();
            v.sort();
            if v.is_empty() {
                return Err(GenerateError::Invalid(format!(
                    "`{}` has no .obj files",
                    p.display()
                )));
            }
            files.extend(v);
        } else {
            files.push(p.clone());
        }
    }
    // Load and check every mesh of this part before writing anything.
    let part = opts.shard.range(files.len());
    let mut meshes = Vec::new();
    for f in &files[part.clone()] {
        let (mut m, report): (Mesh, _) = Mesh::load_obj(f)?;
        if report.degenerate_faces + report.duplicate_faces > 0 {
            warn(format!(
                "`{}`: skipped {} degenerate and {} duplicate faces",
                f.display(),
                report.degenerate_faces,
                report.duplicate_faces
            ));
        }
        let t = m
            .normalise_unit_ball()
            .map_err(|e| GenerateError::Invalid(format!("`{}`: {e}", f.display())))?;
        meshes.push((m, t));
    }
    let mut manifest = prepare(opts, 3, files.len(), "mesh")?;
    let (first, todo) = (part.start, part.len());
    for (k, (file, (mesh, t))) in files[part].iter().zip(meshes).enumerate() {
        if opts.stopped() {
            break;
        }
        let i = first + k;
        let name = format!("mesh_{}", stem(file));
        if complete(&manifest, &opts.out, &name) {
            progress(i + 1 - first, todo, &name, true);
            continue;
        }
        let entry = ShapeEntry {
            source: Some(file.display().to_string()),
            normalisation: Some(Normalisation {
                centre: t.centre.iter().map(|&c| c as f64).collect(),
                scale: t.scale as f64,
            }),
            ..ShapeEntry::new(&name, "mesh")
        };
        write_shape(
            &mut manifest,
            opts,
            entry,
            &MeshSource::new(mesh),
            shape_seed(opts.seed, i),
        )?;
        progress(i + 1 - first, todo, &name, false);
    }
    // Also when the part is empty or every shape was there: an empty part merges.
    manifest.save(&opts.out)?;
    Ok(manifest)
}
