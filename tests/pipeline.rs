//! The whole pipeline through the `idrag` binary: data, meshes, metrics, training,
//! probing, editing and the demo. One integration-test binary (CI compile time).

use idrag_datasets_gen::{Manifest, read_npz};
use idrag_mesh::{Mesh, MeshDistance};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository, as `cargo test` tells this binary when it runs it; the path
/// compiled in only when run by hand, since a test binary reused from a build cache
/// may have been built in another clone.
fn repo() -> PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| env!("CARGO_MANIFEST_DIR").into())
}

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_idrag"))
        .args(args)
        .current_dir(repo())
        .output()
        .expect("idrag runs")
}

/// Runs `idrag`, expects success, returns stdout.
fn ok(args: &[&str]) -> String {
    let o = run(args);
    assert!(
        o.status.success(),
        "idrag {args:?} failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).to_string()
}

/// Runs `idrag`, expects a clean failure (an error, not a panic), returns stderr.
fn fails(args: &[&str]) -> String {
    let o = run(args);
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(!o.status.success(), "idrag {args:?} should fail");
    assert!(!err.contains("panicked"), "idrag {args:?} panicked:\n{err}");
    err
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("idrag-pipeline-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn meshes() -> PathBuf {
    repo().join("tests/data/meshes")
}

/// `idrag gen glyph` of `count` shapes with `samples` samples each into `out`; stdout.
fn gen_glyphs(out: &Path, count: usize, samples: usize) -> String {
    let (count, samples) = (count.to_string(), samples.to_string());
    ok(&[
        "gen",
        "glyph",
        "--count",
        &count,
        "--samples",
        &samples,
        "--out",
        s(out),
    ])
}

/// `idrag edit` arguments: the model's (`--model ...`), the edit file, the output.
fn edit_args<'a>(model: &[&'a str], spec: &'a str, out: &'a str) -> Vec<&'a str> {
    let mut args = vec!["edit"];
    args.extend_from_slice(model);
    args.extend(["--spec", spec, "--out", out]);
    args
}

fn json(text: &str) -> serde_json::Value {
    serde_json::from_str(text).expect("JSON output")
}

#[test]
fn models_lists_the_families_with_their_parameters() {
    let v = json(&ok(&["models", "--json"]));
    let find = |n: &str| {
        v.as_array()
            .unwrap()
            .iter()
            .find(|m| m["name"] == n)
            .cloned()
            .unwrap()
    };
    assert_eq!(find("table")["parameters"].as_array().unwrap().len(), 12);
    assert_eq!(find("vase")["parameters"].as_array().unwrap().len(), 23);
    assert!(find("glyph")["parameters"].as_array().unwrap().len() >= 8);
    assert_eq!(find("glyph")["dimension"], 2);
    let p = &find("table")["parameters"][0];
    for key in ["name", "default", "min", "max", "meaning"] {
        assert!(!p[key].is_null(), "parameter lacks {key}");
    }
    let one = json(&ok(&["models", "torus", "--json"]));
    assert_eq!(one["name"], "torus");
    assert!(fails(&["models", "teapot"]).contains("teapot"));
}

fn check_dataset(dir: &Path, count: usize, dim: usize) -> Manifest {
    let m = Manifest::load(dir).unwrap();
    assert_eq!(m.shapes.len(), count);
    assert_eq!(m.dim as usize, dim);
    for e in &m.shapes {
        let a = read_npz(&dir.join(&e.file)).unwrap();
        let (pos, neg) = (&a["pos"], &a["neg"]);
        assert_eq!(pos.shape[1], dim + 1);
        assert_eq!(neg.shape[1], dim + 1);
        assert_eq!(pos.shape[0] + neg.shape[0], m.samples_per_shape);
        assert!(pos.rows().all(|r| r[dim] >= 0.0) && neg.rows().all(|r| r[dim] < 0.0));
    }
    m
}

#[test]
fn gen_writes_deepsdf_samples_resumes_and_is_deterministic() {
    let out = tmp("tables");
    let args = [
        "gen",
        "table",
        "--count",
        "2",
        "--seed",
        "1",
        "--samples",
        "3000",
        "--resolution",
        "96",
        "--out",
        s(&out),
    ];
    ok(&args);
    let m = check_dataset(&out, 2, 3);
    assert_eq!(m.shapes[0].params.len(), 12);
    let first = std::fs::read(out.join(&m.shapes[0].file)).unwrap();
    // A rerun skips what is complete and leaves the files as they were.
    let again = ok(&args);
    assert!(again.contains("0 new"), "{again}");
    assert_eq!(std::fs::read(out.join(&m.shapes[0].file)).unwrap(), first);
    // The same seed elsewhere gives the same bytes.
    let out2 = tmp("tables2");
    let mut args2 = args;
    args2[11] = s(&out2);
    ok(&args2);
    assert_eq!(std::fs::read(out2.join(&m.shapes[0].file)).unwrap(), first);
    for (fam, dim) in [("vase", 3), ("glyph", 2)] {
        let d = tmp(fam);
        ok(&[
            "gen",
            fam,
            "--count",
            "2",
            "--seed",
            "3",
            "--samples",
            "2000",
            "--resolution",
            "64",
            "--out",
            s(&d),
        ]);
        check_dataset(&d, 2, dim);
        let _ = std::fs::remove_dir_all(&d);
    }
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(&out2);
}

#[test]
fn gen_font_reads_real_fonts() {
    let fonts = Path::new("/usr/share/fonts/truetype/dejavu");
    assert!(
        fonts.is_dir(),
        "the tests need fonts-dejavu-core (installed by .ci/run)"
    );
    let out = tmp("fonts");
    ok(&[
        "gen",
        "font",
        "--fonts",
        s(fonts),
        "--char",
        "b",
        "--samples",
        "2000",
        "--out",
        s(&out),
    ]);
    let m = check_dataset(&out, std::fs::read_dir(fonts).unwrap().count(), 2);
    // The manifest keeps the character, so that `idrag eval` scores against it.
    assert!(
        m.shapes
            .iter()
            .all(|e| e.normalisation.is_some() && e.source.is_some() && e.character == Some('b'))
    );
    // A character that the font lacks: an error naming the font and the character, no files.
    let bad = tmp("nofont");
    let err = fails(&[
        "gen",
        "font",
        "--fonts",
        s(fonts),
        "--char",
        "\u{E123}",
        "--samples",
        "100",
        "--out",
        s(&bad),
    ]);
    assert!(err.contains("DejaVu") && err.contains("no glyph"), "{err}");
    assert!(!bad.join("manifest.json").exists());
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn bad_generator_input_is_reported_and_leaves_nothing() {
    let out = tmp("bad");
    assert!(
        fails(&[
            "gen",
            "model",
            "--model",
            "spaceship",
            "--count",
            "1",
            "--out",
            s(&out)
        ])
        .contains("spaceship")
    );
    assert!(fails(&["gen", "table", "--count", "0", "--out", s(&out)]).contains("count"));
    std::fs::create_dir_all(&out).unwrap();
    let model = out.join("broken.json");
    std::fs::write(&model, "{\"name\": \"x\",\n \"dim\": 3, \"params\": [,]}").unwrap();
    let err = fails(&[
        "gen",
        "model",
        "--model",
        s(&model),
        "--count",
        "1",
        "--out",
        s(&out.join("d")),
    ]);
    assert!(err.contains("line 2"), "{err}");
    assert!(!out.join("d").join("manifest.json").exists());
    let err = fails(&[
        "gen",
        "table",
        "--count",
        "1",
        "--out",
        "/proc/idrag-cannot-write",
    ]);
    assert!(err.contains("/proc/idrag-cannot-write"), "{err}");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn gen_mesh_signs_are_right_on_open_and_real_meshes() {
    let out = tmp("meshes");
    let (spot, bunny) = (
        meshes().join("spot.obj"),
        meshes().join("stanford-bunny.obj"),
    );
    ok(&[
        "gen",
        "mesh",
        s(&spot),
        s(&bunny),
        "--samples",
        "5000",
        "--out",
        s(&out),
    ]);
    let m = check_dataset(&out, 2, 3);
    assert!(m.shapes.iter().all(|e| {
        e.normalisation
            .as_ref()
            .is_some_and(|n| n.centre.len() == 3)
    }));
    // The fast winding number against the exact one, away from the surface, on every real mesh.
    for name in ["spot", "stanford-bunny", "fandisk", "teapot", "cow"] {
        let (mut mesh, _) = Mesh::load_obj(&meshes().join(format!("{name}.obj"))).unwrap();
        mesh.normalise_unit_ball().unwrap();
        let sd = MeshDistance::new(&mesh);
        let pts = idrag_mesh::uniform_points(3000, 1.0, 7);
        let (mut agree, mut n) = (0, 0);
        for p in pts {
            let d = sd.signed_distance(p);
            if d.abs() > 0.01 {
                n += 1;
                let exact_inside = sd.bvh.winding_number_exact(p) > 0.5;
                agree += ((d < 0.0) == exact_inside) as usize;
            }
        }
        assert!(
            agree as f64 >= 0.995 * n as f64,
            "{name}: {agree}/{n} signs agree"
        );
    }
    // The bunny's open base: in the slab just above its lowest point, where the holes are,
    // the sign agrees with the exact winding number, and the slab does hold inside points.
    let (mut b, _) = Mesh::load_obj(&bunny).unwrap();
    b.normalise_unit_ball().unwrap();
    let (lo, hi) = b.bounds().unwrap();
    let sd = MeshDistance::new(&b);
    let (mut inside, mut agree, mut n) = (0, 0, 0);
    for i in 0..40 {
        for k in 0..40 {
            for j in 0..4 {
                let p = [
                    lo[0] + (hi[0] - lo[0]) * (i as f32 + 0.5) / 40.0,
                    lo[1] + 0.02 + 0.02 * j as f32,
                    lo[2] + (hi[2] - lo[2]) * (k as f32 + 0.5) / 40.0,
                ];
                let d = sd.signed_distance(p);
                if d.abs() > 0.01 {
                    n += 1;
                    let exact = sd.bvh.winding_number_exact(p) > 0.5;
                    agree += ((d < 0.0) == exact) as usize;
                    inside += exact as usize;
                }
            }
        }
    }
    assert!(
        inside > 50 && agree as f64 >= 0.995 * n as f64,
        "bunny base: {agree}/{n} agree, {inside} inside"
    );
    // The teapot (not watertight): the body's centre is inside, far corners outside.
    let (mut t, _) = Mesh::load_obj(&meshes().join("teapot.obj")).unwrap();
    t.normalise_unit_ball().unwrap();
    let (tl, th) = t.bounds().unwrap();
    let tc: Vec<f32> = tl
        .iter()
        .zip(th.iter())
        .map(|(a, b)| 0.5 * (a + b))
        .collect();
    let sd = MeshDistance::new(&t);
    assert!(sd.signed_distance([tc[0], tc[1], tc[2]]) < 0.0);
    assert!(sd.signed_distance([0.95, 0.95, 0.95]) > 0.0);
    // Bad meshes are named.
    let bad = tmp("badobj");
    std::fs::create_dir_all(&bad).unwrap();
    std::fs::write(bad.join("point.obj"), "v 0 0 0\n").unwrap();
    let err = fails(&[
        "gen",
        "mesh",
        s(&bad.join("point.obj")),
        "--out",
        s(&bad.join("o")),
    ]);
    assert!(err.contains("point.obj"), "{err}");
    assert!(fails(&["gen", "mesh", "nope.obj", "--out", s(&bad.join("o"))]).contains("nope.obj"));
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(&bad);
}

#[test]
fn mesh_and_metrics_agree_with_analytic_answers() {
    let out = tmp("mesh");
    std::fs::create_dir_all(&out).unwrap();
    let obj = out.join("sphere.obj");
    ok(&[
        "mesh",
        "--model",
        "sphere",
        "--param",
        "radius=0.45",
        "--out",
        s(&obj),
        "--resolution",
        "64",
    ]);
    let (m, _) = Mesh::load_obj(&obj).unwrap();
    assert!(m.is_watertight());
    // Distance of the mesh's vertices and of surface samples to the true sphere, vs the grid spacing.
    let h = 2.0 / 64.0;
    let samples = idrag_mesh::sample_surface(&m, 20000, 1);
    let worst = samples
        .points
        .iter()
        .map(|p| ((p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 0.45).abs())
        .fold(0.0f32, f32::max);
    assert!(worst < h, "worst distance {worst} vs spacing {h}");
    // Metrics: a mesh against itself, and against a sphere 0.02 larger (by hand: Chamfer 0.02, IoU (0.45/0.47)³).
    let big = out.join("big.obj");
    ok(&[
        "mesh",
        "--model",
        "sphere",
        "--param",
        "radius=0.47",
        "--out",
        s(&big),
        "--resolution",
        "64",
    ]);
    let same = json(&ok(&[
        "metrics",
        s(&obj),
        s(&obj),
        "--json",
        "--samples",
        "20000",
    ]));
    assert!(same["chamfer_l1"].as_f64().unwrap() < 2e-3, "{same}");
    assert!((same["iou"].as_f64().unwrap() - 1.0).abs() < 1e-9);
    let v = json(&ok(&[
        "metrics",
        s(&obj),
        s(&big),
        "--json",
        "--samples",
        "20000",
        "--iou-points",
        "400000",
    ]));
    assert!(
        (v["chamfer_l1"].as_f64().unwrap() - 0.02).abs() < 3e-3,
        "{v}"
    );
    let iou = (0.45f64 / 0.47).powi(3);
    assert!(
        (v["iou"].as_f64().unwrap() - iou).abs() < 0.02,
        "{v} vs {iou}"
    );
    assert!(v["normal_consistency"].as_f64().unwrap() > 0.99);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn probe_prints_exact_curvatures() {
    let v = json(&ok(&[
        "probe",
        "--model",
        "sphere",
        "--param",
        "radius=0.5",
        "--point",
        "0.5,0,0",
        "--json",
    ]));
    let k = &v["points"][0]["curvatures"];
    assert!(
        (k[0].as_f64().unwrap() - 2.0).abs() < 1e-5 && (k[1].as_f64().unwrap() - 2.0).abs() < 1e-5,
        "{k}"
    );
    let v = json(&ok(&[
        "probe", "--model", "torus", "--point", "0.7,0,0", "--point", "0,0,-0.3", "--json",
    ]));
    assert!((v["points"][1]["curvatures"][1].as_f64().unwrap() + 1.0 / 0.3).abs() < 1e-5);
    assert!(fails(&["probe", "--model", "circle", "--point", "1,2,3"]).contains("2D"));
    assert!(fails(&["probe", "--model", "circle", "--point", "1,x"]).contains("1,x"));
}

#[test]
fn edits_write_reports_and_results_that_chain() {
    let out = tmp("edit");
    std::fs::create_dir_all(&out).unwrap();
    let spec = out.join("grow.json");
    std::fs::write(
        &spec,
        r#"{"constraints": [{"kind": "drag", "source": [0.3, 0.0], "target": [0.36, 0.0], "terms": {"curvature": 0.01}}],
            "solver": {"iterations": 800}, "freeze": ["cx", "cy"]}"#,
    )
    .unwrap();
    ok(&edit_args(
        &["--model", "circle", "--param", "radius=0.3"],
        s(&spec),
        s(&out.join("a")),
    ));
    for f in ["report.json", "result.json", "before.png", "after.png"] {
        assert!(out.join("a").join(f).is_file(), "{f}");
    }
    let report = json(&std::fs::read_to_string(out.join("a/report.json")).unwrap());
    for key in [
        "energy_before",
        "energy_after",
        "iterations",
        "stop_reason",
        "seconds",
        "theta0",
        "theta",
    ] {
        assert!(!report[key].is_null(), "report lacks {key}");
    }
    let c = &report["constraints"][0];
    assert!(
        c["residual"].as_f64().unwrap() < 2e-3
            && !c["terms_before"].is_null()
            && !c["terms_after"].is_null()
    );
    let result = json(&std::fs::read_to_string(out.join("a/result.json")).unwrap());
    let r = result["params"]["radius"].as_f64().unwrap();
    assert!((r - 0.36).abs() < 3e-3, "radius {r}");
    // The result feeds the next edit: the source of a second drag is on the new circle.
    std::fs::write(
        &spec,
        r#"{"constraints": [{"kind": "drag", "source": [0.36, 0.0], "target": [0.4, 0.0]}],
            "solver": {"iterations": 600}, "freeze": ["cx", "cy"]}"#,
    )
    .unwrap();
    ok(&edit_args(
        &[
            "--model",
            "circle",
            "--params",
            s(&out.join("a/result.json")),
        ],
        s(&spec),
        s(&out.join("b")),
    ));
    let r2 = json(&std::fs::read_to_string(out.join("b/result.json")).unwrap())["params"]["radius"]
        .as_f64()
        .unwrap();
    assert!((r2 - 0.4).abs() < 3e-3, "radius {r2}");
    // compare writes the three panels and both reports.
    ok(&[
        "compare",
        "--model",
        "circle",
        "--params",
        s(&out.join("a/result.json")),
        "--spec",
        s(&spec),
        "--out",
        s(&out.join("c")),
    ]);
    assert!(out.join("c/compare.png").is_file() && out.join("c/baseline/report.json").is_file());
    let b = json(&std::fs::read_to_string(out.join("c/baseline/report.json")).unwrap());
    assert_eq!(b["baseline"], true);
    // Bad edit files name the field.
    std::fs::write(
        &spec,
        r#"{"constraints": [{"kind": "drag", "source": [0.0, 0.0], "target": [0.1, 0.0]}]}"#,
    )
    .unwrap();
    let err = fails(&edit_args(
        &["--model", "circle"],
        s(&spec),
        s(&out.join("x")),
    ));
    assert!(err.contains("constraints[0].source"), "{err}");
    let err = fails(&edit_args(
        &["--model", "circle"],
        "missing.json",
        s(&out.join("x")),
    ));
    assert!(err.contains("missing.json"), "{err}");
    let err = fails(&edit_args(
        &["--model", "no/such/checkpoint/", "--shape", "0"],
        s(&spec),
        s(&out.join("x")),
    ));
    assert!(err.contains("no/such/checkpoint"), "{err}");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_small_decoder_trains_on_both_devices_and_is_probed_edited_and_reconstructed() {
    let out = tmp("train");
    let data = out.join("data");
    ok(&[
        "gen",
        "model",
        "--model",
        "circle",
        "--count",
        "3",
        "--seed",
        "2",
        "--samples",
        "4000",
        "--out",
        s(&data),
    ]);
    let cfg = out.join("config.json");
    std::fs::write(
        &cfg,
        r#"{"decoder": {"dim": 2, "latent": 8, "hidden": 32, "layers": 2}, "epochs": 30, "shapes_per_batch": 3,
            "samples_per_shape": 512, "lr_weights": 0.002, "lr_latents": 0.002, "checkpoint_every": 10}"#,
    )
    .unwrap();
    let run = out.join("run");
    ok(&[
        "train",
        "--data",
        s(&data),
        "--out",
        s(&run),
        "--config",
        s(&cfg),
        "--epochs",
        "20",
    ]);
    ok(&[
        "train",
        "--data",
        s(&data),
        "--out",
        s(&run),
        "--config",
        s(&cfg),
        "--epochs",
        "30",
        "--resume",
    ]);
    let log = std::fs::read_to_string(run.join("train_log.csv")).unwrap();
    assert_eq!(log.lines().count(), 31);
    assert!(run.join("loss.png").is_file());
    // The deprecated ndarray backend (the `ndarray` feature) runs the same loop; a
    // build without it refuses the device by naming the feature.
    let nd_out = out.join("nd");
    let nd = [
        "train",
        "--data",
        s(&data),
        "--out",
        s(&nd_out),
        "--config",
        s(&cfg),
        "--epochs",
        "2",
        "--device",
        "ndarray",
    ];
    let built = json(&ok(&["devices", "--json"]))["built"].clone();
    if built.as_array().unwrap().iter().any(|b| b == "ndarray") {
        ok(&nd);
    } else {
        let err = fails(&nd);
        assert!(err.contains("--features ndarray"), "{err}");
    }
    // Probe and edit the trained decoder.
    let v = json(&ok(&[
        "probe",
        "--model",
        s(&run),
        "--shape",
        "1",
        "--point",
        "0.1,0.2",
        "--json",
    ]));
    assert!(v["points"][0]["value"].as_f64().unwrap().is_finite());
    assert!(fails(&["probe", "--model", s(&run), "--point", "0,0"]).contains("--shape"));
    assert!(
        fails(&[
            "probe",
            "--model",
            s(&run),
            "--shape",
            "7",
            "--point",
            "0,0"
        ])
        .contains("3 shapes")
    );
    ok(&[
        "reconstruct",
        "--checkpoint",
        s(&run),
        "--samples",
        s(&data.join("circle_0000.npz")),
        "--out",
        s(&out.join("rec")),
        "--iterations",
        "50",
    ]);
    let rec = json(&std::fs::read_to_string(out.join("rec/latent.json")).unwrap());
    assert_eq!(rec["latent"].as_array().unwrap().len(), 8);
    // A corrupt checkpoint is an error naming the file, and nothing is overwritten.
    let latest = json(&std::fs::read_to_string(run.join("latest.json")).unwrap());
    let dir = run.join(latest["dir"].as_str().unwrap());
    std::fs::write(dir.join("decoder.bpk"), b"garbage").unwrap();
    let err = fails(&[
        "probe",
        "--model",
        s(&run),
        "--shape",
        "0",
        "--point",
        "0,0",
    ]);
    assert!(err.contains("decoder.bpk"), "{err}");
    let err = fails(&["train", "--data", s(&out), "--out", s(&out.join("r2"))]);
    assert!(err.contains("manifest"), "{err}");
    let _ = std::fs::remove_dir_all(&out);
}

/// What a newcomer reads: long work reports progress in a log (stderr a pipe here,
/// as in CI), an error says each cause once, counts have their plurals and `eval`
/// prints numbers, not `Some(..)`.
#[test]
fn messages_read_well_in_a_log() {
    let out = tmp("messages");
    let o = Command::new(env!("CARGO_BIN_EXE_idrag"))
        .args([
            "gen",
            "glyph",
            "--count",
            "3",
            "--samples",
            "20000",
            "--out",
            s(&out),
        ])
        .env("IDRAG_PROGRESS_SECONDS", "0.05")
        .output()
        .unwrap();
    assert!(o.status.success());
    let log = String::from_utf8_lossy(&o.stderr);
    let line = log
        .lines()
        .find(|l| l.starts_with("shapes"))
        .unwrap_or_default();
    assert!(line.contains("/3") && line.contains("elapsed"), "{log}");
    let err = fails(&[
        "train",
        "--data",
        s(&out.join("nowhere")),
        "--out",
        s(&out.join("r")),
    ]);
    assert!(!err.contains("Caused by"), "a cause repeated:\n{err}");
    assert_eq!(err.matches("no manifest.json").count(), 1, "{err}");
    let text = ok(&[
        "eval",
        "--checkpoint",
        "checkpoints/glyphs",
        "--shapes",
        "2",
    ]);
    assert!(!text.contains("Some(") && !text.contains("None"), "{text}");
    assert!(text.contains("held out -"), "{text}");
    let one = ok(&[
        "edit",
        "--model",
        "circle",
        "--spec",
        "circle-grow",
        "--out",
        s(&out.join("e")),
        "--size",
        "32",
    ]);
    assert!(!one.contains(" 1 iterations"), "{one}");
    // The application names an input as the library knows it (`steps`, `shape`);
    // the command line shows it as its flag, also inside a longer message.
    let png = out.join("p.png");
    for (args, says) in [
        (
            vec!["bench", "train", "--steps", "0"],
            "Error: --steps must be at least 1",
        ),
        (
            vec!["render", "--model", "checkpoints/glyphs"],
            "--shape is missing",
        ),
        (
            vec!["render", "--model", "circle", "--latent", "z.json"],
            "--latent is for checkpoints",
        ),
    ] {
        let mut args = args;
        if args[0] == "render" {
            args.extend(["--out", s(&png)]);
        }
        let err = fails(&args);
        assert!(err.contains(says), "{args:?}: {err}");
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn the_demo_runs_on_the_shipped_checkpoint() {
    let out = tmp("demo");
    let text = ok(&["demo", "--out", s(&out)]);
    assert!(text.contains("demo finished"), "{text}");
    for e in [
        "glyph-bolder",
        "glyph-italic",
        "glyph-taller",
        "table-raise",
    ] {
        for f in [
            "compare.png",
            "ours/report.json",
            "baseline/report.json",
            "ours/after.png",
            "edit.json",
        ] {
            assert!(out.join(e).join(f).is_file(), "{e}/{f}");
        }
        let r = json(&std::fs::read_to_string(out.join(e).join("ours/report.json")).unwrap());
        assert!(r["energy_after"].as_f64().unwrap() <= r["energy_before"].as_f64().unwrap());
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn the_reference_edit_agrees_with_the_reference_outputs() {
    // docs/method.md: initial loss to 1e-4 relative, the trace of the first 100 steps to a few %,
    // the final |z − z0| to 1 % (the time is a benchmark, not a test).
    let v = json(&ok(&[
        "bench",
        "edit",
        "--problem",
        "tests/data/bench/small2d_init.npz",
        "--precision",
        "f64",
        "--json",
    ]));
    assert_eq!(v["path"], "kernel", "{v}");
    let f = |k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k} in {v}"));
    assert!(f("initial_energy_relative_error") < 1e-4, "{v}");
    assert!(f("trace_first_100_median_relative_error") < 0.05, "{v}");
    assert!(f("dz_relative_error") < 0.01, "{v}");
    let x = v["final_floating_x"].as_array().unwrap();
    let rx = v["reference_final_floating_x"].as_array().unwrap();
    for (a, b) in x.iter().zip(rx) {
        assert!(
            (a.as_f64().unwrap() - b.as_f64().unwrap()).abs() < 5e-3,
            "{v}"
        );
    }
    // DeepSDF's size builds its own problem; a few steps lower the energy.
    let d = json(&ok(&[
        "bench",
        "edit",
        "--model",
        "8x512",
        "--iterations",
        "20",
        "--json",
    ]));
    assert!(d["reference_dz"].is_null() && d["field"].as_str().unwrap().contains("8 × 512"));
    assert!(
        d["final_energy"].as_f64().unwrap() < d["initial_energy"].as_f64().unwrap(),
        "{d}"
    );
}

#[test]
fn probe_paths_agree_on_the_shipped_decoder() {
    let args = |path: &str| {
        json(&ok(&[
            "probe",
            "--model",
            "checkpoints/glyphs",
            "--shape",
            "2",
            "--point",
            "0.3,0.1",
            "--point",
            "-0.2,0.4",
            "--path",
            path,
            "--json",
        ]))
    };
    let (r, f) = (args("reference"), args("fast"));
    assert_eq!(f["path"], "fast");
    for i in 0..2 {
        for key in ["value", "gradient", "hessian", "curvatures"] {
            let (a, b) = (
                r["points"][i][key].to_string(),
                f["points"][i][key].to_string(),
            );
            let va: Vec<f64> = a
                .replace(['[', ']'], "")
                .split(',')
                .map(|x| x.parse().unwrap())
                .collect();
            let vb: Vec<f64> = b
                .replace(['[', ']'], "")
                .split(',')
                .map(|x| x.parse().unwrap())
                .collect();
            for (x, y) in va.iter().zip(&vb) {
                assert!((x - y).abs() <= 1e-9 * (1.0 + x.abs()), "{key}: {x} vs {y}");
            }
        }
    }
    assert!(
        fails(&[
            "probe", "--model", "sphere", "--point", "0.5,0,0", "--path", "fast"
        ])
        .contains("reference")
    );
}

#[test]
fn metrics_of_2d_contours_agree_with_hand_values() {
    let out = tmp("contours");
    std::fs::create_dir_all(&out).unwrap();
    let (a, b) = (out.join("a.obj"), out.join("b.obj"));
    ok(&[
        "mesh",
        "--model",
        "circle",
        "--param",
        "radius=0.4",
        "--out",
        s(&a),
        "--resolution",
        "256",
    ]);
    ok(&[
        "mesh",
        "--model",
        "circle",
        "--param",
        "radius=0.3",
        "--out",
        s(&b),
        "--resolution",
        "256",
    ]);
    let v = json(&ok(&[
        "metrics",
        s(&a),
        s(&b),
        "--json",
        "--iou-points",
        "250000",
    ]));
    // By hand: Chamfer 0.1 both ways; IoU = (0.3/0.4)².
    assert!(
        (v["chamfer_l1"].as_f64().unwrap() - 0.1).abs() < 2e-3,
        "{v}"
    );
    assert!((v["iou"].as_f64().unwrap() - 0.5625).abs() < 0.01, "{v}");
    assert!(fails(&["metrics", s(&a), "tests/data/meshes/spot.obj"]).contains("2D contour"));
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn derivatives_of_the_shipped_decoder_match_finite_differences() {
    let (x, y, h) = (0.3, 0.1, 1e-4);
    let pts = [(x, y), (x + h, y), (x - h, y), (x, y + h), (x, y - h)];
    let mut args = vec![
        "probe".to_string(),
        "--model".into(),
        "checkpoints/glyphs".into(),
        "--shape".into(),
        "5".into(),
        "--json".into(),
    ];
    for (a, b) in pts {
        args.push("--point".into());
        args.push(format!("{a},{b}"));
    }
    let v = json(&ok(&args.iter().map(|s| s.as_str()).collect::<Vec<_>>()));
    let p = |i: usize| &v["points"][i];
    let val = |i: usize| p(i)["value"].as_f64().unwrap();
    let grad = |i: usize, c: usize| p(i)["gradient"][c].as_f64().unwrap();
    let (gx, gy) = ((val(1) - val(2)) / (2.0 * h), (val(3) - val(4)) / (2.0 * h));
    let tol = |a: f64| 1e-5 * (1.0 + a.abs());
    assert!(
        (grad(0, 0) - gx).abs() < tol(gx) && (grad(0, 1) - gy).abs() < tol(gy),
        "{gx} {gy} vs {}",
        p(0)
    );
    // Hessian rows against differences of the gradient.
    let hxx = (grad(1, 0) - grad(2, 0)) / (2.0 * h);
    let hxy = (grad(3, 0) - grad(4, 0)) / (2.0 * h);
    let hyy = (grad(3, 1) - grad(4, 1)) / (2.0 * h);
    let hs = &p(0)["hessian"];
    for (a, b) in [
        (hs[0][0].as_f64().unwrap(), hxx),
        (hs[0][1].as_f64().unwrap(), hxy),
        (hs[1][1].as_f64().unwrap(), hyy),
    ] {
        assert!((a - b).abs() < 1e-3 * (1.0 + b.abs()), "{a} vs {b}");
    }
}

#[test]
fn the_figure_examples_are_listed_and_run() {
    let list = json(&ok(&["examples", "--json"]));
    let list = list.as_array().unwrap();
    assert!(list.len() >= 5, "{list:?}");
    for e in list {
        let file = e["file"].as_str().unwrap();
        assert!(std::path::Path::new(file).is_file(), "{file}");
        let model = e["model"].as_str().unwrap();
        if model.starts_with("checkpoints/") {
            assert!(Path::new(model).join("latest.json").is_file(), "{model}");
        } else {
            assert!(ok(&["models", model]).contains("parameters"), "{model}");
        }
    }
    let out = tmp("examples");
    let text = ok(&[
        "examples",
        "--only",
        "fig8-rounded-corner-steps",
        "--run",
        out.to_str().unwrap(),
    ]);
    assert!(text.contains("ours:"), "{text}");
    let dir = out.join("fig8-rounded-corner-steps");
    for f in [
        "compare.png",
        "edit.json",
        "ours/report.json",
        "baseline/report.json",
    ] {
        assert!(dir.join(f).is_file(), "{f}");
    }
    let r = json(&std::fs::read_to_string(dir.join("ours/report.json")).unwrap());
    assert_eq!(r["path"], "kernel");
    assert!(fails(&["examples", "--only", "no-such-figure"]).contains("no example"));
    // A second run into the same folder: the index shows both, in Chromium.
    let text = ok(&["examples", "--only", "circle-grow", "--run", s(&out)]);
    assert!(
        text.contains("index.html: every example run into"),
        "{text}"
    );
    let index = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert_eq!(index.matches("<figure").count(), 2, "{index}");
    if browser_ready() {
        let o = Command::new("node")
            .arg(repo().join("tests/e2e/index.mjs"))
            .arg(format!("file://{}", out.join("index.html").display()))
            .arg(out.join("shots"))
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(out.join("shots/index.png").is_file());
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn the_neural_drag_benchmark_measures_edits_against_the_true_tables() {
    let run = |solver: &str| {
        json(&ok(&[
            "bench",
            "neural-drag",
            "--cases",
            "2",
            "--solver",
            solver,
            "--json",
        ]))
    };
    let (lm, adam) = (run("lm"), run("adam"));
    assert_eq!(lm["family"], "table");
    for v in [&lm, &adam] {
        let cases = v["cases"].as_array().unwrap();
        assert_eq!(cases.len(), 2, "{v}");
        for c in cases {
            // The drag goes where the true table at p* has the feature.
            assert!(c["drag_length"].as_f64().unwrap() > 0.002, "{c}");
            // The unedited table is not the intended one, and both are tables: the
            // distance is of the drag's size, not of a broken surface.
            let unedited = c["chamfer_unedited"].as_f64().unwrap();
            assert!(unedited > 0.001 && unedited < 0.05, "{c}");
            for m in ["ours", "baseline"] {
                let o = &c[m];
                assert!(o["chamfer"].as_f64().unwrap() < 0.05, "{c}");
                assert!(o["components"].as_u64().unwrap() >= 1, "{c}");
                assert!(o["iterations"].as_u64().unwrap() >= 1, "{c}");
            }
        }
    }
    // The same seed gives the same cases to both solvers.
    assert_eq!(lm["cases"][0]["target"], adam["cases"][0]["target"]);
    // LM lands its drags (the target on the edited surface) and ends closer to the
    // intended table than Adam with the demo's settings, which drifts the latent.
    // These two cases (the default seed) end closer to the intended table than the
    // unedited one (`bench neural-drag` measures how often over 24).
    for c in lm["cases"].as_array().unwrap() {
        assert!(c["ours"]["residual"].as_f64().unwrap() < 1e-4, "{c}");
        let (ours, unedited) = (
            c["ours"]["chamfer"].as_f64(),
            c["chamfer_unedited"].as_f64(),
        );
        assert!(ours < unedited, "{c}");
    }
    // (At the default 128³: coarser meshes' own error hides the difference.)
    let chamfer = |v: &serde_json::Value| -> f64 {
        let cases = v["cases"].as_array().unwrap();
        cases
            .iter()
            .map(|c| c["ours"]["chamfer"].as_f64().unwrap())
            .sum()
    };
    assert!(chamfer(&lm) < chamfer(&adam), "LM {lm} / Adam {adam}");

    // The edit options it measures are recorded with the run, and named when wrong.
    let options = json(&ok(&[
        "bench",
        "neural-drag",
        "--cases",
        "1",
        "--alpha",
        "offset",
        "--trust-radius",
        "0.02",
        "--json",
    ]));
    assert_eq!(options["alpha"], "offset", "{options}");
    assert_eq!(options["trust_radius"], 0.02, "{options}");
    assert_eq!(lm["alpha"], 1.0, "{lm}");
    assert!(
        options["cases"][0]["ours"]["chamfer"]
            .as_f64()
            .unwrap()
            .is_finite()
    );
    let err = fails(&["bench", "neural-drag", "--alpha", "bigger"]);
    assert!(err.contains("--alpha") && err.contains("`offset`"), "{err}");
}

#[test]
fn the_live_benchmark_drags_a_circle_without_a_browser() {
    // The top of a circle of radius 0.3 dragged up by 0.1: the radius can follow.
    let rows = json(&ok(&[
        "bench", "live", "--model", "circle", "--length", "0.1", "--moves", "20", "--json",
    ]));
    let v = &rows[0];
    assert_eq!(
        rows.as_array().map(Vec::len),
        Some(1),
        "one model asked for"
    );
    assert!((v["source"][1].as_f64().unwrap() - 0.5).abs() < 1e-3, "{v}");
    let frames = v["surfaces_while_moving"].as_u64().unwrap();
    assert!(frames >= 1, "{v}");
    // A 2D model's frames are its field images, exact at their θ.
    assert_eq!(v["exact_frames"].as_u64(), Some(frames), "{v}");
    assert!(v["final_residual"].as_f64().unwrap() < 1e-4, "{v}");
    // The release's surface comes after its solve.
    let release = v["release_to_surface_ms"].as_f64().unwrap();
    assert!(release >= v["release_solve_ms"].as_f64().unwrap(), "{v}");
    // The same drag through the HTTP API streamed its surfaces: at least a third of
    // the in-process loop's rate (the stream skips only frames made while one is
    // sent); the bench fails when its stream ends without the final surface.
    let http = &v["http"];
    let rate = http["surfaces_per_second"].as_f64().unwrap();
    assert!(
        rate >= v["surfaces_per_second"].as_f64().unwrap() / 3.0,
        "{v}"
    );
}

/// `idrag bench live`'s scripted drag `o` on built-in `model` with `param` set.
fn live_bench_of(
    model: &str,
    param: &str,
    o: &idrag_bench::live::LiveBenchOptions,
) -> idrag_bench::live::LiveBench {
    let doc = idrag_studio::ModelDocument::open(&idrag_app::ModelSource {
        model: model.into(),
        params: vec![param.into()],
        ..Default::default()
    })
    .unwrap();
    idrag_bench::live::live_bench(&doc, o).unwrap()
}

/// The live loop on a procedural sphere, as `idrag bench live` drives it: previews
/// come as one mesh then positions, carried within a Chamfer of an exact remesh at
/// their θ, with exact refreshes behind them, and the release's exact surface.
#[test]
fn a_live_drag_carries_the_exact_mesh_and_refreshes_it() {
    let o = idrag_bench::live::LiveBenchOptions {
        length: 0.1,
        moves: 40,
        checked: 4,
        ..Default::default()
    };
    let b = live_bench_of("sphere", "radius=0.4", &o);
    eprintln!(
        "sphere: {:.1} surfaces/s, chamfer ≤ {:?}, refresh {:?} ms, release {:.0} ms",
        b.surfaces_per_second, b.max_chamfer, b.median_refresh_ms, b.release_to_surface_ms
    );
    assert!(b.surfaces_while_moving >= 5, "{b:?}");
    // The page has the mesh the drag starts from: positions only, and a growing
    // sphere keeps its topology, so no mesh is sent whole while the mouse moves.
    let moving = &b.frames[..b.surfaces_while_moving];
    assert!(moving.iter().all(|f| !f.full_mesh), "{moving:?}");
    assert!(b.refreshes >= 1, "an exact refresh came while moving");
    assert!(b.min_faces > 10_000, "{}", b.min_faces);
    let chamfer = b.max_chamfer.expect("frames were checked");
    assert!(chamfer < 0.004, "{chamfer}");
    assert!(b.median_error.unwrap() < 1e-3);
    // The dragged top followed the target: radius + cy reached the target's height.
    assert!(b.final_residual < 1e-3, "{}", b.final_residual);
}

/// A page mesh far finer than a live drag needs (a cylinder of radius 0.4 across
/// the domain at 128³: about 52,000 faces) is replaced by the first refresh, a
/// remesh with fewer faces that keeps the live frames' least, although projections
/// could follow the growing radius: its projections then cost what that mesh costs.
#[test]
fn a_live_drag_replaces_a_heavy_page_mesh_by_a_lighter_remesh() {
    let o = idrag_bench::live::LiveBenchOptions {
        origin: [1.0, 0.0, 0.0],
        toward: [-1.0, 0.0, 0.0],
        direction: [1.0, 0.0, 0.0],
        length: 0.05,
        moves: 30,
        checked: 2,
        ..Default::default()
    };
    let b = live_bench_of("cylinder", "radius=0.4", &o);
    let min = idrag_app::live::LiveOptions::default().min_faces;
    let page = b.frames[0].faces;
    assert!(
        page as f64 > idrag_app::live::HEAVY_PAGE_MESH * min as f64,
        "the page mesh has {page} faces"
    );
    let moving = &b.frames[..b.surfaces_while_moving];
    let remesh = moving
        .iter()
        .find(|f| f.full_mesh)
        .unwrap_or_else(|| panic!("no mesh was sent while moving: {moving:?}"));
    assert!(
        remesh.faces < page && remesh.faces as f64 >= 0.9 * min as f64,
        "the remesh has {} faces, the page's {page}",
        remesh.faces
    );
    assert!(b.max_chamfer.unwrap() < 0.004, "{:?}", b.max_chamfer);
}

#[test]
fn the_drag_benchmark_reports_ground_truth_errors() {
    let v = json(&ok(&[
        "bench", "drag", "--cases", "2", "--model", "circle", "--model", "snowman", "--json",
    ]));
    for m in ["circle", "snowman"] {
        let s = &v["models"][m];
        assert_eq!(s["cases"], 2, "{v}");
        for k in [
            "median_feature_error_ours",
            "median_feature_error_baseline",
            "median_chamfer_ours",
            "median_chamfer_baseline",
            "median_ms_per_edit_ours",
        ] {
            let x = s[k].as_f64().unwrap_or_else(|| panic!("{m} {k} in {v}"));
            assert!(x.is_finite() && x >= 0.0, "{m} {k} {x}");
        }
    }
    assert_eq!(v["overall"]["cases"], 4);
    // The circle's features are exact rays from its centre: a drag to them is met.
    assert!(
        v["models"]["circle"]["median_feature_error_ours"]
            .as_f64()
            .unwrap()
            < 0.01,
        "{v}"
    );
    // A model's cases depend on the seed and the model only, not on the others run.
    let alone = json(&ok(&[
        "bench", "drag", "--cases", "2", "--model", "snowman", "--json",
    ]));
    for k in ["median_feature_error_ours", "median_chamfer_baseline"] {
        assert_eq!(
            alone["models"]["snowman"][k], v["models"]["snowman"][k],
            "{k}"
        );
    }
    // Every case is listed with both outcomes, and the strata add up.
    let cases = v["case_results"].as_array().unwrap();
    assert_eq!(cases.len(), 4);
    for c in cases {
        for m in ["ours", "baseline"] {
            assert!(c[m]["iterations"].as_u64().unwrap() > 0, "{c}");
            assert!(c[m]["stop_reason"].is_string(), "{c}");
        }
    }
    let strata = &v["strata"];
    let n = |k: &str| strata[k]["cases"].as_u64().unwrap();
    assert_eq!(n("tangential") + n("normal"), 4);
    assert_eq!(n("preserved") + n("changed"), 4);
    // --unique freezes what a case does not move: those parameters stay at θ₀.
    let u = json(&ok(&[
        "bench", "drag", "--cases", "2", "--model", "snowman", "--unique", "--json",
    ]));
    assert_eq!(u["mode"], "unique");
    for c in u["case_results"].as_array().unwrap() {
        let (t0, ts) = (
            c["theta0"].as_array().unwrap(),
            c["theta_star"].as_array().unwrap(),
        );
        for m in ["ours", "baseline"] {
            let th = c[m]["theta"].as_array().unwrap();
            for i in (0..t0.len()).filter(|&i| t0[i] == ts[i]) {
                assert_eq!(th[i], t0[i], "{m} moved a frozen parameter: {c}");
            }
        }
    }
    assert!(fails(&["bench", "drag", "--model", "nope"]).contains("nope"));
}

/// `idrag studio` on a free port, killed when dropped.
struct Studio {
    child: std::process::Child,
    addr: String,
}

impl Studio {
    fn start(args: &[&str]) -> Studio {
        use std::io::BufRead;
        let mut child = Command::new(env!("CARGO_BIN_EXE_idrag"))
            .arg("studio")
            .args(args)
            .args(["--port", "0"])
            .current_dir(repo())
            .stdout(std::process::Stdio::piped())
            .spawn()
            .expect("idrag studio starts");
        let out = child.stdout.take().unwrap();
        let mut addr = None;
        for line in std::io::BufReader::new(out).lines() {
            let line = line.unwrap();
            if let Some(rest) = line.strip_prefix("open http://") {
                addr = rest.split('/').next().map(str::to_string);
                break;
            }
        }
        Studio {
            addr: addr.expect("the studio prints its URL"),
            child,
        }
    }

    /// One HTTP/1.1 request; (status, body).
    fn call(&self, method: &str, path: &str, body: Option<&str>) -> (u16, String) {
        use std::io::{Read, Write};
        let mut s = std::net::TcpStream::connect(&self.addr).unwrap();
        let b = body.unwrap_or("");
        write!(
            s,
            "{method} {path} HTTP/1.1\r\nHost: {}\r\nConnection: close\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{b}",
            self.addr,
            b.len()
        )
        .unwrap();
        let mut raw = Vec::new();
        s.read_to_end(&mut raw).unwrap();
        let text = String::from_utf8_lossy(&raw).to_string();
        let (head, rest) = text.split_once("\r\n\r\n").expect("an HTTP response");
        let status = head.split(' ').nth(1).unwrap().parse().unwrap();
        let body = if head
            .to_ascii_lowercase()
            .contains("transfer-encoding: chunked")
        {
            let (mut out, mut r) = (String::new(), rest);
            while let Some((len, tail)) = r.split_once("\r\n") {
                let n = usize::from_str_radix(len.trim(), 16).unwrap();
                if n == 0 {
                    break;
                }
                out += &tail[..n];
                r = &tail[n + 2..];
            }
            out
        } else {
            rest.to_string()
        };
        (status, body)
    }

    fn json(&self, method: &str, path: &str, body: Option<&str>) -> serde_json::Value {
        let (status, text) = self.call(method, path, body);
        assert!(status < 300, "{method} {path}: {status} {text}");
        json(&text)
    }
}

/// One raw HTTP exchange: (status, body).
fn raw_http(addr: &str, request: &[u8]) -> (u16, String) {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    s.write_all(request).unwrap();
    let mut out = Vec::new();
    let _ = s.read_to_end(&mut out);
    let text = String::from_utf8_lossy(&out).to_string();
    let status = text
        .split(' ')
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    let body = text
        .split_once("\r\n\r\n")
        .map(|(_, b)| b.to_string())
        .unwrap_or_default();
    (status, body)
}

impl Drop for Studio {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[test]
fn the_studio_edits_a_shipped_checkpoint_and_its_export_replays_with_idrag_edit() {
    let st = Studio::start(&["--model", "checkpoints/glyphs", "--shape", "0"]);
    let model = st.json("GET", "/api/model", None);
    assert_eq!(model["kind"], "neural");
    assert_eq!(model["dim"], 2);
    // The page's header names the checkpoint and the shape.
    assert_eq!(model["title"], "checkpoints/glyphs, shape 0");
    let id = st.json("POST", "/api/sessions", None)["session"]
        .as_str()
        .unwrap()
        .to_string();
    // A click to the right of the letter's middle, snapped onto its outline.
    let mut source = None;
    for x in [0.6, 0.5, 0.4, 0.3] {
        let (status, body) = st.call(
            "POST",
            &format!("/api/sessions/{id}/pick"),
            Some(&format!(r#"{{"point": [{x}, 0.0], "radius": 0.3}}"#)),
        );
        if status == 200 {
            source = Some(json(&body)["point"].clone());
            break;
        }
        assert_eq!(status, 422, "{body}");
    }
    let source = source.expect("the letter has an outline right of its centre");
    let (sx, sy) = (source[0].as_f64().unwrap(), source[1].as_f64().unwrap());
    let edit = format!(
        r#"{{"spec": {{"constraints": [{{"kind": "drag", "source": [{sx}, {sy}], "target": [{}, {sy}],
            "terms": {{"curvature": 0.01}}}}],
          "solver": {{"iterations": 300}}}}}}"#,
        sx + 0.05
    );
    let job = st.json("POST", &format!("/api/sessions/{id}/edit"), Some(&edit));
    assert_eq!(job["state"], "running");
    let mut done = serde_json::Value::Null;
    for _ in 0..600 {
        done = st.json("GET", &format!("/api/sessions/{id}/job"), None);
        if done["state"] != "running" {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    assert_eq!(done["state"], "done", "{done}");
    let state = st.json("GET", &format!("/api/sessions/{id}"), None);
    assert_eq!(state["edit"]["report"]["path"], "kernel");
    assert!(state["latent_change"].as_f64().unwrap() > 0.0, "{state}");
    let (status, view) = st.call("GET", &format!("/api/sessions/{id}/view?size=32"), None);
    assert_eq!(status, 200);
    assert!(view.starts_with("\u{FFFD}PNG"), "a PNG");

    // The exported edit replays with `idrag edit` to the same latent code.
    let (status, exported) = st.call("GET", &format!("/api/sessions/{id}/export/edit.json"), None);
    assert_eq!(status, 200);
    let dir = tmp("studio-replay");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("edit.json");
    std::fs::write(&file, &exported).unwrap();
    assert_eq!(
        state["replay_command"],
        "idrag edit --model checkpoints/glyphs --shape 0 --spec edit.json --out edit-out"
    );
    let out = dir.join("out");
    ok(&edit_args(
        &["--model", "checkpoints/glyphs", "--shape", "0"],
        s(&file),
        s(&out),
    ));
    let result = json(&std::fs::read_to_string(out.join("result.json")).unwrap());
    assert_eq!(
        result["latent"], state["theta"],
        "replay differs from the studio's edit"
    );
    // A start of the wrong kind is refused, naming the file.
    let bad = dir.join("bad.json");
    std::fs::write(
        &bad,
        r#"{"constraints": [{"kind": "pin", "point": [0.5, 0]}], "start": {"params": {"radius": 1}}}"#,
    )
    .unwrap();
    let err = fails(&edit_args(
        &["--model", "checkpoints/glyphs", "--shape", "0"],
        s(&bad),
        s(&out),
    ));
    assert!(
        err.contains("start.latent") && err.contains("bad.json"),
        "{err}"
    );
    // A start outside a parameter's range is refused like `--param` (not clamped).
    std::fs::write(
        &bad,
        r#"{"constraints": [{"kind": "pin", "point": [0.5, 0]}], "start": {"params": {"radius": 2}}}"#,
    )
    .unwrap();
    let err = fails(&edit_args(&["--model", "circle"], s(&bad), s(&out)));
    assert!(
        err.contains("start.params") && err.contains("radius"),
        "{err}"
    );
    // A mesh cannot be opened, and a taken port is reported.
    let err = fails(&["studio", "--model", s(&meshes().join("spot.obj"))]);
    assert!(err.contains("no parameters to edit"), "{err}");
    let port = st.addr.rsplit(':').next().unwrap();
    let err = fails(&["studio", "--model", "circle", "--port", port]);
    assert!(err.contains("cannot listen"), "{err}");
    // Without --model the studio opens the paper's emoji.
    let default = Studio::start(&[]);
    let m = default.json("GET", "/api/model", None);
    assert!(m["describe"].as_str().unwrap().contains("emoji"), "{m}");
}

/// Whether the browser tests can run here; under `.ci/run` (IDRAG_REQUIRE_BROWSER) they
/// must.
fn browser_ready() -> bool {
    let root = repo();
    let chromium = std::env::var("IDRAG_CHROMIUM").unwrap_or("/usr/bin/chromium".into());
    let ready = Path::new(&chromium).is_file()
        && root.join("tests/e2e/node_modules/playwright-core").is_dir();
    if !ready {
        // CI (.ci/run) installs both and sets IDRAG_REQUIRE_BROWSER, so there this fails.
        assert!(
            std::env::var_os("IDRAG_REQUIRE_BROWSER").is_none(),
            "the browser test needs {chromium} (apt-get install chromium) and `npm ci --prefix tests/e2e`"
        );
        eprintln!("skipped: no {chromium} or tests/e2e/node_modules (see .ci/run)");
    }
    ready
}

/// Runs a browser script against a studio; the JSON summary it prints last.
fn browser_script(script: &str, st: &Studio, out: &Path) -> serde_json::Value {
    let root = repo();
    let o = Command::new("node")
        .arg(root.join("tests/e2e").join(script))
        .arg(format!("http://{}/", st.addr))
        .arg(out)
        .output()
        .expect("node runs");
    assert!(
        o.status.success(),
        "the browser test {script} failed:\n{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    json(String::from_utf8_lossy(&o.stdout).lines().last().unwrap())
}

#[test]
fn the_studio_draws_a_table_decoder_with_webgl_and_a_drag_up_edits_it() {
    if !browser_ready() {
        return;
    }
    let st = Studio::start(&["--model", "checkpoints/tables", "--shape", "0"]);
    let out = tmp("studio-e2e-3d");
    let summary = browser_script("studio3d.mjs", &st, &out);
    for shot in [
        "before.png",
        "orbited.png",
        "live.png",
        "after.png",
        "page.png",
    ] {
        assert!(out.join(shot).is_file(), "{shot}");
    }
    eprintln!(
        "studio 3D: release to surface {} ms (edit {} s)",
        summary["release_to_surface_ms"], summary["edit_seconds"]
    );
    // The exported edit replays with `idrag edit` to the latent the page showed.
    let replay = out.join("replay");
    ok(&edit_args(
        &["--model", "checkpoints/tables", "--shape", "0"],
        s(&out.join("edit.json")),
        s(&replay),
    ));
    let result = json(&std::fs::read_to_string(replay.join("result.json")).unwrap());
    let page = summary["latent"].as_array().unwrap();
    let replayed = result["latent"].as_array().unwrap();
    assert_eq!(page.len(), replayed.len());
    for (a, b) in page.iter().zip(replayed) {
        let (a, b) = (a.as_f64().unwrap(), b.as_f64().unwrap());
        assert!(
            (a - b).abs() <= 1e-6 * a.abs().max(1.0),
            "latent {a} vs replayed {b}"
        );
    }
    // The drag's target lies on the edited surface (probed on the replayed latent).
    let t: Vec<String> = summary["target"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.to_string())
        .collect();
    let probe = json(&ok(&[
        "probe",
        "--model",
        "checkpoints/tables",
        "--latent",
        s(&replay.join("result.json")),
        "--point",
        &t.join(","),
        "--json",
    ]));
    let f = probe["points"][0]["value"].as_f64().unwrap_or(f64::NAN);
    assert!(
        f.abs() <= 2e-3,
        "the target is {f} off the edited surface: {probe}"
    );
    // The live drag drew surfaces while moving, and the one drawn half way is the
    // exact surface at its θ within a bound loose enough for a loaded machine
    // (`idrag bench live` measures the rate and fidelity on an idle one).
    let rate = summary["surfaces_per_second"].as_f64().unwrap_or(0.0);
    let exact = out.join("live-exact.obj");
    ok(&[
        "mesh",
        "--model",
        "checkpoints/tables",
        "--latent",
        s(&out.join("live-frame.json")),
        "--resolution",
        "128",
        "--out",
        s(&exact),
    ]);
    let (drawn, _) = idrag_mesh::Mesh::load_obj(&out.join("live-frame.obj")).unwrap();
    let (base, _) = idrag_mesh::Mesh::load_obj(&out.join("live-base.obj")).unwrap();
    let (truth, _) = idrag_mesh::Mesh::load_obj(&exact).unwrap();
    let chamfer = idrag_mesh::chamfer(
        &drawn,
        &truth,
        idrag_mesh::Sampling {
            samples: 20_000,
            seed: 3,
        },
    )
    .chamfer_l1;
    let uncarried = idrag_mesh::chamfer(
        &base,
        &truth,
        idrag_mesh::Sampling {
            samples: 20_000,
            seed: 3,
        },
    )
    .chamfer_l1;
    eprintln!(
        "studio 3D live drag: {} surfaces drawn while moving, {rate:.1} per second (median per frame: decode {} ms, upload {} ms, draw {} ms; a mouse move {} ms); the one half way: {}, Chamfer {chamfer:.4} to the exact mesh at its θ (the mesh it was carried from: {uncarried:.4})",
        summary["intermediate_surfaces"],
        summary["median_decode_ms"],
        summary["median_upload_ms"],
        summary["median_draw_ms"],
        summary["median_move_ms"],
        summary["sampled_frame"]
    );
    assert!(rate >= 4.0, "{summary}");
    assert!(drawn.faces.len() >= 15_000, "{} faces", drawn.faces.len());
    // The frame half way is carried from the last mesh frame; how far depends on how
    // busy the machine is (the refresh lags under load), so the check is relative:
    // carried to its θ, the drawn frame is closer to the exact surface there than
    // the mesh it was carried from (or as close, when that mesh is of that θ).
    // `idrag bench live` measures the frames' quality on a quiet machine.
    assert!(
        chamfer <= uncarried + 1e-5,
        "the drawn frame is {chamfer} from the exact surface, the mesh it was carried from {uncarried}"
    );
    // The edited table keeps the parts of the one it started from (no stretcher torn
    // loose, no leg broken).
    let parts = |source: &[&str], name: &str| {
        let obj = out.join(name);
        let mut args = vec!["mesh", "--model", "checkpoints/tables"];
        args.extend_from_slice(source);
        args.extend_from_slice(&["--out", s(&obj), "--resolution", "128"]);
        ok(&args);
        let (mesh, _) = idrag_mesh::Mesh::load_obj(&obj).unwrap();
        let sizes = mesh.component_sizes();
        let total: usize = sizes.iter().sum();
        sizes.iter().filter(|&&n| n * 200 >= total).count()
    };
    let latent = replay.join("result.json");
    assert_eq!(
        parts(&["--latent", s(&latent)], "edited.obj"),
        parts(&["--shape", "0"], "unedited.obj"),
        "the edit changed the table's parts"
    );
}

#[test]
fn the_studio_page_drags_a_circle_in_headless_chromium() {
    if !browser_ready() {
        return;
    }
    let st = Studio::start(&["--model", "circle", "--param", "radius=0.3"]);
    let out = tmp("studio-e2e");
    let summary = browser_script("studio.mjs", &st, &out);
    for shot in ["before.png", "after.png", "page.png"] {
        assert!(out.join(shot).is_file(), "{shot}");
    }
    // The edit the page made replays with `idrag edit` to the shape it showed.
    let replay = out.join("replay");
    ok(&edit_args(
        &["--model", "circle"],
        s(&out.join("edit.json")),
        s(&replay),
    ));
    let result = json(&std::fs::read_to_string(replay.join("result.json")).unwrap());
    let p = &result["params"];
    assert_eq!(
        serde_json::json!([p["radius"], p["cx"], p["cy"]]),
        summary["after"],
        "{summary}"
    );
}

/// Issue 38, item 1: a model file whose every shown string carries markup (its
/// name, description, parameter names and meanings, its folder and file names, and
/// so the notes and the replay line) scripts nothing on the studio page.
#[test]
fn no_string_of_a_model_file_runs_as_markup_on_the_studio_page() {
    if !browser_ready() {
        return;
    }
    let dir = tmp("studio-markup").join("<svg onload=alert('folder')>");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("<img src=x onerror=alert('file')>.json");
    let model = serde_json::json!({
        "name": "<svg onload=alert('name')>",
        "description": "<img src=x onerror=alert('description')> a circle",
        "dim": 2,
        "params": [
            {"name": "r", "default": 0.4, "min": 0.1, "max": 0.8,
             "meaning": "<iframe src=javascript:alert('meaning')></iframe>"},
            {"name": "<img src=x onerror=\"window.__ran='parameter'\">", "default": 0.0,
             "min": 0.0, "max": 1.0, "meaning": "<b>unused</b>"}
        ],
        "shape": {"op": "circle", "radius": "r"}
    });
    std::fs::write(&file, model.to_string()).unwrap();
    let st = Studio::start(&["--model", s(&file)]);
    let out = tmp("studio-markup-out");
    let summary = browser_script("markup.mjs", &st, &out);
    assert!(out.join("markup.png").is_file());
    eprintln!("markup shown as text: {summary}");
}

/// `idrag plot RUN` redraws a run's loss.png from its train_log.csv (the shipped
/// checkpoints' pictures were drawn by an older plot), and names what is missing.
#[test]
fn plot_draws_a_runs_loss_from_its_log() {
    let run = tmp("plot");
    let err = fails(&["plot", s(&run)]);
    assert!(err.contains("is not a run directory"), "{err}");
    std::fs::create_dir_all(&run).unwrap();
    let err = fails(&["plot", s(&run)]);
    assert!(err.contains("has no train_log.csv"), "{err}");
    std::fs::copy(
        repo().join("checkpoints/tables/train_log.csv"),
        run.join("train_log.csv"),
    )
    .unwrap();
    assert!(ok(&["plot", s(&run)]).contains("loss.png"));
    let img = image::open(run.join("loss.png")).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (640, 400));
    // Two curves in their legend colours, not a blank frame.
    let coloured = img
        .pixels()
        .filter(|p| p.0.iter().max().unwrap() - p.0.iter().min().unwrap() > 80)
        .count();
    assert!(coloured > 500, "{coloured} coloured pixels");
    // The log's columns reordered (a spreadsheet's save): the same picture.
    let text = std::fs::read_to_string(run.join("train_log.csv")).unwrap();
    let reordered: String = text
        .lines()
        .map(|l| l.split(',').rev().collect::<Vec<_>>().join(",") + "\n")
        .collect();
    std::fs::write(run.join("train_log.csv"), reordered).unwrap();
    ok(&["plot", s(&run)]);
    assert_eq!(image::open(run.join("loss.png")).unwrap().to_rgb8(), img);
    let _ = std::fs::remove_dir_all(&run);
}

/// Symmetric mean distance between two 2D point sets (brute force).
fn point_set_chamfer(a: &[[f32; 2]], b: &[[f32; 2]]) -> f64 {
    let one_way = |a: &[[f32; 2]], b: &[[f32; 2]]| {
        a.iter()
            .map(|p| {
                b.iter()
                    .map(|q| ((p[0] - q[0]) as f64).hypot((p[1] - q[1]) as f64))
                    .fold(f64::INFINITY, f64::min)
            })
            .sum::<f64>()
            / a.len() as f64
    };
    0.5 * (one_way(a, b) + one_way(b, a))
}

/// The adaptive mesher against the dense one at the same resolution: the same
/// components (loops in 2D), watertight where dense is, Chamfer ≤ 1e-4.
fn adaptive_matches_dense(name: &str, sdf: &dyn idrag_sdf::Sdf, res: usize) {
    use idrag_mesh::{MeshOptions, ZeroSet, mesh_zero_set};
    let mesh = |opts: MeshOptions| {
        mesh_zero_set(sdf, &opts, &mut |_| {}).unwrap_or_else(|e| panic!("{name}: {e}"))
    };
    let adaptive = mesh(MeshOptions::at(res));
    let dense = mesh(MeshOptions::dense(res));
    assert!(
        adaptive.stats.evaluated < dense.stats.evaluated,
        "{name}: the adaptive mesher evaluated {} of {} points",
        adaptive.stats.evaluated,
        dense.stats.evaluated
    );
    match (adaptive.zero_set, dense.zero_set) {
        (ZeroSet::Surface(a), ZeroSet::Surface(d)) => {
            assert_eq!(a.components(), d.components(), "{name}: components");
            assert_eq!(a.is_watertight(), d.is_watertight(), "{name}: watertight");
            let c = idrag_mesh::chamfer(
                &a,
                &d,
                idrag_mesh::Sampling {
                    samples: 20_000,
                    seed: 3,
                },
            )
            .chamfer_l1;
            assert!(c <= 1e-4, "{name}: Chamfer {c}");
        }
        (ZeroSet::Contour(a), ZeroSet::Contour(d)) => {
            assert_eq!(a.loops.len(), d.loops.len(), "{name}: loops");
            let c = point_set_chamfer(&a.points, &d.points);
            assert!(c <= 1e-4, "{name}: Chamfer {c}");
        }
        _ => panic!("{name}: a surface and a contour"),
    }
}

/// The default renderer against sphere tracing on the shipped vase decoder, whose
/// zero set has pits finer than a mesh cell in its thin wall: they showed as dark
/// specks (4 at 256² with a 128³ mesh, before mesh points inside the wall were
/// retraced). Pixel by pixel, the pictures agree within the shading's tolerance
/// except along silhouettes, and no pixel is a speck.
#[test]
fn the_raster_renderer_draws_a_thin_walled_vase_as_sphere_tracing_does() {
    let decoder = [
        "--model",
        "checkpoints/vases",
        "--shape",
        "0",
        "--resolution",
        "128",
    ];
    raster_agrees_with_trace("vase-specks", &decoder, 256);
    // A procedural vase whose wall (0.012) is thinner than the default mesh's cell
    // (0.0156 at 512²): it streaked until the renderer meshed finer by itself.
    let thin = ["--model", "vase", "--param", "wall=0.012"];
    raster_agrees_with_trace("vase-streaks", &thin, 512);
}

/// The default renderer's picture against sphere tracing's, pixel by pixel: within
/// the shading's tolerance except along silhouettes, and no pixel inside the
/// surface's picture a dark speck.
fn raster_agrees_with_trace(name: &str, model: &[&str], size: u32) {
    let out = tmp(name);
    std::fs::create_dir_all(&out).unwrap();
    let picture = |renderer: &str| {
        let file = out.join(format!("{renderer}.png"));
        let size = format!("{size}x{size}");
        let mut args = vec!["render", "--size", &size, "--renderer", renderer];
        args.extend_from_slice(model);
        args.extend_from_slice(&["--out", s(&file)]);
        ok(&args);
        image::open(&file).unwrap().to_rgb8()
    };
    let (mesh, trace) = (picture("mesh"), picture("trace"));
    let lum = |img: &image::RgbImage, x: u32, y: u32| -> i32 {
        img.get_pixel(x, y).0.iter().map(|&c| c as i32).sum()
    };
    let (mut specks, mut close, mut covered) = (Vec::new(), 0, 0);
    for y in 1..size - 1 {
        for x in 1..size - 1 {
            let (m, t) = (lum(&mesh, x, y), lum(&trace, x, y));
            if t < 700 {
                covered += 1;
                close += usize::from((m - t).abs() <= 30);
            }
            let near = |img: &image::RgbImage| {
                [(1, 0), (-1, 0), (0, 1), (0, -1)].map(|(dx, dy): (i32, i32)| {
                    lum(img, (x as i32 + dx) as u32, (y as i32 + dy) as u32)
                })
            };
            let around = near(&mesh);
            // Inside the surface's picture: a silhouette pixel may differ by coverage.
            let inside = around.iter().chain(&near(&trace)).all(|&l| l < 700);
            if inside && m < around.iter().min().unwrap() - 40 && t - m > 40 {
                specks.push((x, y));
            }
        }
    }
    assert!(specks.is_empty(), "{name}: dark specks at {specks:?}");
    assert!(covered > 5000, "{name}: {covered} pixels of vase");
    assert!(
        close as f64 >= 0.97 * covered as f64,
        "{name}: {close} of {covered} pixels within 30 of the traced picture"
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn adaptive_meshes_are_the_dense_meshes_of_models_and_shipped_decoders() {
    for family in idrag_shape::families::all() {
        let model = (family.build)();
        let sdf = idrag_shape::ProceduralSdf::new(&model, &model.defaults());
        let res = if model.dim == 2 { 200 } else { 64 };
        adaptive_matches_dense(family.name, &sdf, res);
    }
    let root = repo();
    let device = burn::tensor::Device::flex();
    for (run, shapes, res) in [
        ("checkpoints/glyphs", 0..4, 256),
        ("checkpoints/tables", 0..1, 96),
    ] {
        let ck = idrag_model::Checkpoint::load(&root.join(run), &device).unwrap();
        let net = std::sync::Arc::new(idrag_model::DecoderNet::of(&ck.decoder));
        for i in shapes {
            let field = idrag_model::ShapeDecoder::new(net.clone(), &ck.code(i).unwrap());
            adaptive_matches_dense(&format!("{run} shape {i}"), &field, res);
        }
    }
}

#[test]
fn an_exported_decoder_evaluates_in_numpy_to_idrags_values() {
    let out = tmp("export");
    std::fs::create_dir_all(&out).unwrap();
    // 100 points in [-1, 1]³ (a fixed low-discrepancy sequence).
    let points: Vec<String> = (0..100)
        .map(|i| {
            let f = |a: f64| 2.0 * ((0.5 + i as f64 * a) % 1.0) - 1.0;
            format!(
                "{:.6},{:.6},{:.6}",
                f(0.618_034),
                f(0.754_878),
                f(0.569_840)
            )
        })
        .collect();
    let mut probe = vec![
        "probe",
        "--model",
        "checkpoints/tables",
        "--shape",
        "2",
        "--json",
    ];
    for p in &points {
        probe.extend(["--point", p.as_str()]);
    }
    let want: Vec<f64> = json(&ok(&probe))["points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["value"].as_f64().unwrap())
        .collect();
    assert_eq!(want.len(), 100);
    for ext in ["safetensors", "npz"] {
        let file = out.join(format!("tables.{ext}"));
        ok(&[
            "export",
            "--checkpoint",
            "checkpoints/tables",
            "--out",
            s(&file),
        ]);
        let again = fails(&[
            "export",
            "--checkpoint",
            "checkpoints/tables",
            "--out",
            s(&file),
        ]);
        assert!(again.contains("exists"), "{again}");
        let o = Command::new("python3")
            .arg("examples/numpy/decoder.py")
            .arg(&file)
            .arg("2")
            .args(&points)
            .current_dir(repo())
            .output()
            .expect("python3 runs");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let got: Vec<f64> = serde_json::from_slice(&o.stdout).unwrap();
        for (g, w) in got.iter().zip(&want) {
            assert!((g - w).abs() <= 1e-5, "{ext}: numpy {g} vs idrag {w}");
        }
    }
    let inside = fails(&[
        "export",
        "--checkpoint",
        "checkpoints/tables",
        "--out",
        "checkpoints/tables/w.npz",
    ]);
    assert!(inside.contains("inside the checkpoint"), "{inside}");
    assert!(!Path::new("checkpoints/tables/w.npz").exists());
}

// Submodules of this one binary (files directly in tests/ would be binaries of their own).
#[path = "pipeline/ci.rs"]
mod ci;
#[path = "pipeline/devices.rs"]
mod devices;
#[path = "pipeline/docs.rs"]
mod docs;
#[path = "pipeline/fig10.rs"]
mod fig10;
#[path = "pipeline/fuzz.rs"]
mod fuzz;
#[path = "pipeline/hostile.rs"]
mod hostile;
#[path = "pipeline/python.rs"]
mod python;
#[path = "pipeline/topology.rs"]
mod topology;

/// The crate graph in the README's "What is here" is the one the manifests declare.
#[test]
fn the_readme_s_crate_graph_is_the_workspace_s() {
    use std::collections::{BTreeMap, BTreeSet};
    let short = |package: &str| package.trim_start_matches("idrag-").to_string();
    let mut code: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut dirs: Vec<PathBuf> = std::fs::read_dir("crates")
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    dirs.push("datasets-gen".into());
    for dir in dirs {
        let toml = std::fs::read_to_string(dir.join("Cargo.toml")).unwrap();
        let name = toml
            .lines()
            .find_map(|l| l.strip_prefix("name = \""))
            .unwrap()
            .trim_end_matches('"');
        // Only [dependencies]: dev-dependencies may reach anywhere.
        let deps = toml.split("[dependencies]").nth(1).unwrap_or("");
        let deps = deps.split("\n[").next().unwrap();
        let set = deps
            .lines()
            .filter_map(|l| l.split('.').next().filter(|d| d.starts_with("idrag-")))
            .map(short)
            .collect();
        code.insert(short(name), set);
    }
    let readme = std::fs::read_to_string("README.md").unwrap();
    let block = readme
        .split("nothing depends upward")
        .nth(1)
        .and_then(|r| r.split("```").nth(1))
        .expect("the crate graph block");
    let mut doc: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for line in block.lines().filter(|l| !l.trim().is_empty()) {
        match line.split_once('─') {
            Some((name, deps)) => {
                let deps = deps.trim_start_matches('>').trim();
                doc.insert(
                    name.trim().into(),
                    deps.split(", ").map(|d| d.trim().to_string()).collect(),
                );
            }
            None => {
                let line = line.split('(').next().unwrap();
                for name in line.split_whitespace() {
                    doc.insert(name.into(), BTreeSet::new());
                }
            }
        }
    }
    assert_eq!(doc, code);
}

/// Issue 20: an installed `idrag` (a copy of the binary outside the repository, run
/// from another directory) finds the shipped checkpoints: the demo runs, and
/// `--model checkpoints/NAME` opens the embedded copy, written once into the data
/// directory (`XDG_DATA_HOME/idrag`, or `IDRAG_DATA` when set).
/// The binary copied alone into `ROOT/bin`, run from the empty `ROOT/work` with its
/// data directory under `ROOT` (as a user who installed it would).
struct Installed {
    root: PathBuf,
    work: PathBuf,
    idrag: PathBuf,
}

impl Installed {
    fn new(name: &str) -> Installed {
        let root = tmp(name);
        let (bin, work) = (root.join("bin"), root.join("work"));
        std::fs::create_dir_all(&bin).unwrap();
        std::fs::create_dir_all(&work).unwrap();
        let idrag = bin.join("idrag");
        std::fs::copy(env!("CARGO_BIN_EXE_idrag"), &idrag).unwrap();
        Installed { root, work, idrag }
    }

    fn run(&self, args: &[&str], env: &[(&str, &Path)]) -> Output {
        let mut c = Command::new(&self.idrag);
        c.args(args)
            .current_dir(&self.work)
            .env_remove("IDRAG_DATA")
            .env("HOME", &self.root)
            .env("XDG_DATA_HOME", self.root.join("data"));
        for (k, v) in env {
            c.env(k, v);
        }
        c.output().unwrap()
    }

    /// Runs, expects success, returns stdout.
    fn ok(&self, args: &[&str]) -> String {
        let o = self.run(args, &[]);
        assert!(
            o.status.success(),
            "idrag {args:?} from an empty directory:\n{}",
            String::from_utf8_lossy(&o.stderr)
        );
        String::from_utf8_lossy(&o.stdout).to_string()
    }
}

#[test]
fn the_installed_binary_runs_the_demo_from_any_directory() {
    let inst = Installed::new("installed");
    let (root, work) = (&inst.root, &inst.work);
    let installed = |args: &[&str], env: &[(&str, &Path)]| inst.run(args, env);
    let o = installed(&["demo", "--out", "demo-out"], &[]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        text.contains("shipped decoder checkpoints/tables"),
        "{text}"
    );
    for edit in [
        "glyph-bolder",
        "glyph-italic",
        "glyph-taller",
        "table-raise",
    ] {
        assert!(
            work.join("demo-out")
                .join(edit)
                .join("compare.png")
                .is_file(),
            "{edit}"
        );
    }
    let shipped = |data: &Path, name: &str| {
        std::fs::read_dir(data)
            .unwrap()
            .map(|e| e.unwrap().path())
            .any(|p| {
                p.join("checkpoints")
                    .join(name)
                    .join("latest.json")
                    .is_file()
            })
    };
    assert!(shipped(&root.join("data/idrag"), "glyphs"));
    // IDRAG_DATA moves the data directory.
    let custom = root.join("custom");
    let o = installed(
        &[
            "probe",
            "--model",
            "checkpoints/vases",
            "--shape",
            "0",
            "--point",
            "0.3,0,0",
        ],
        &[("IDRAG_DATA", &custom)],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(shipped(&custom, "vases"));
    assert!(!shipped(&root.join("data/idrag"), "vases"));
    // A name that is not shipped is still an error that names it.
    let o = installed(
        &["probe", "--model", "checkpoints/nope", "--point", "0,0"],
        &[],
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("checkpoints/nope"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(root);
}

/// Every command `idrag examples` prints and every example edit the README runs work
/// from an empty directory with the binary alone; `--write` writes the files, never
/// over one that exists; and every shipped example has a test of what it shows.
#[test]
fn the_shipped_examples_run_from_an_empty_directory() {
    let inst = Installed::new("examples-anywhere");
    let listed = inst.ok(&["examples"]);
    let commands: Vec<&str> = listed
        .lines()
        .filter_map(|l| l.trim().strip_prefix("idrag "))
        .collect();
    let names = json(&inst.ok(&["examples", "--json"]));
    let names = names.as_array().unwrap();
    assert_eq!(commands.len(), names.len(), "{listed}");
    // The README's example edits, with their optional parts and comments dropped.
    let readme = std::fs::read_to_string(repo().join("README.md")).unwrap();
    let from_readme: Vec<String> = readme
        .lines()
        .filter(|l| l.starts_with("idrag edit ") || l.starts_with("idrag compare "))
        .map(|l| {
            let l = l.split('#').next().unwrap();
            let l = l.split(" [").next().unwrap();
            l.trim_start_matches("idrag ").trim().to_string()
        })
        .collect();
    assert!(from_readme.len() >= 2, "{from_readme:?}");
    for command in commands
        .iter()
        .copied()
        .chain(from_readme.iter().map(|s| s.as_str()))
    {
        let mut args: Vec<&str> = command.split_whitespace().collect();
        // Small images and meshes: the point is that each runs.
        args.extend(["--size", "48", "--resolution", "12"]);
        let said = inst.ok(&args);
        assert!(said.contains("wrote"), "{command}: {said}");
        let out = args[args.iter().position(|a| *a == "--out").unwrap() + 1];
        let made = if args[0] == "compare" {
            "compare.png"
        } else {
            "after.png"
        };
        assert!(inst.work.join(out).join(made).is_file(), "{command}");
    }
    // Written out to read and change, then read back as files.
    let written = inst.ok(&["examples", "--write", "mine"]);
    assert_eq!(written.lines().count(), names.len() + 1, "{written}");
    let file = "mine/edits/circle-grow.json";
    assert!(
        inst.ok(&[
            "edit", "--model", "circle", "--spec", file, "--out", "g", "--size", "48"
        ])
        .contains("edit: ")
    );
    let again = inst.run(&["examples", "--write", "mine"], &[]);
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(!again.status.success() && err.contains("exists"), "{err}");
    // Issue 38, item 11: a folder that cannot take its files (here `edits` is a
    // file) fails the write before any file is placed (it left `figures/` written).
    std::fs::create_dir_all(inst.work.join("blocked")).unwrap();
    std::fs::write(inst.work.join("blocked/edits"), "not a folder").unwrap();
    let blocked = inst.run(&["examples", "--write", "blocked"], &[]);
    let err = String::from_utf8_lossy(&blocked.stderr);
    assert!(
        !blocked.status.success() && err.contains("blocked/edits"),
        "{err}"
    );
    let left: Vec<String> = std::fs::read_dir(inst.work.join("blocked"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(left, ["edits"]);
    // A path to a file that is not there is not taken for the example of its name.
    let o = inst.run(
        &[
            "edit",
            "--model",
            "circle",
            "--spec",
            "examples/edits/circle-grow.json",
            "--out",
            "x",
        ],
        &[],
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success()
            && err.contains("--spec `examples/edits/circle-grow.json`")
            && err.contains("the shipped example of that name is `circle-grow`"),
        "{err}"
    );
    // Each example's claim is tested where its figure is: the test sources name its file.
    let root = repo();
    let sources: String = [
        "crates/drag/src/tests.rs",
        "crates/app/src/whole.rs",
        "tests/pipeline/fig10.rs",
    ]
    .iter()
    .map(|f| std::fs::read_to_string(root.join(f)).unwrap())
    .collect();
    for e in names {
        let file = e["file"].as_str().unwrap();
        assert!(sources.contains(file), "no test of what {file} shows");
    }
    let _ = std::fs::remove_dir_all(&inst.root);
}
