//! Hostile input (issue 19): every reproducer of the issue as a regression test, the
//! files that must never be clobbered, corrupt checkpoints and datasets, and a bounded
//! load test of the studio.

use super::*;

/// Runs `idrag`, expects a clean refusal: exit status 1 or 2 (an error, not a signal
/// or an abort), no panic, and `says` in the message. Returns stderr.
fn refused(args: &[&str], says: &str) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_idrag"))
        .args(args)
        .current_dir(repo())
        .env("RUST_BACKTRACE", "0")
        .output()
        .expect("idrag runs");
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(
        matches!(o.status.code(), Some(1 | 2)),
        "idrag {args:?} should fail cleanly, got {:?}:\n{err}",
        o.status
    );
    assert!(!err.contains("panicked"), "idrag {args:?} panicked:\n{err}");
    assert!(
        err.contains(says),
        "idrag {args:?}: expected `{says}` in:\n{err}"
    );
    err
}

fn strs(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

/// `idrag train --data DATA --out OUT --config CONFIG`.
fn train_args<'a>(data: &'a Path, out: &'a Path, config: &'a str) -> [&'a str; 7] {
    let (data, out) = (s(data), s(out));
    ["train", "--data", data, "--out", out, "--config", config]
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    std::fs::create_dir_all(dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}

fn sphere_model(radius: &str) -> String {
    serde_json::json!({"name": "s", "dim": 3,
        "params": [{"name": "r", "default": 0.5, "min": 0.1, "max": 1.0}],
        "shape": {"op": "sphere", "radius": radius}})
    .to_string()
}

#[test]
fn sizes_beyond_the_limits_are_refused_before_anything_is_allocated() {
    let d = tmp("hostile-sizes");
    let out = d.join("x");
    let o = s(&out);
    // Each of these allocated tens of gigabytes and aborted (exit 134).
    refused(
        &[
            "eval",
            "--checkpoint",
            "checkpoints/glyphs",
            "--resolution",
            "100000",
            "--shapes",
            "1",
        ],
        "the limit on the evaluation grid resolution",
    );
    for res in ["0", "1"] {
        refused(
            &[
                "eval",
                "--checkpoint",
                "checkpoints/glyphs",
                "--resolution",
                res,
                "--shapes",
                "1",
            ],
            "is outside 16..=1024",
        );
    }
    refused(
        &[
            "mesh",
            "--model",
            "sphere",
            "--resolution",
            "4096",
            "--out",
            o,
        ],
        "outside 4..=2048",
    );
    refused(
        &[
            "mesh",
            "--model",
            "sphere",
            "--resolution",
            "1024",
            "--method",
            "dense",
            "--out",
            o,
        ],
        "dense grid resolution",
    );
    let spec = write(
        &d,
        "grow.json",
        r#"{"constraints": [{"kind": "drag", "source": [0.5, 0], "target": [0.6, 0]}]}"#,
    );
    refused(
        &[
            "edit", "--model", "circle", "--spec", &spec, "--out", o, "--size", "100000",
        ],
        "the limit on the image size",
    );
    refused(
        &[
            "render", "--model", "circle", "--out", o, "--size", "9000x16",
        ],
        "--size width = 9000",
    );
    refused(
        &[
            "reconstruct",
            "--checkpoint",
            "checkpoints/glyphs",
            "--samples",
            "x.npz",
            "--out",
            o,
            "--iterations",
            "0",
        ],
        "the limit on the number of iterations",
    );
    refused(
        &[
            "gen",
            "glyph",
            "--count",
            "1",
            "--samples",
            "1000000000",
            "--out",
            o,
        ],
        "--samples = 1000000000",
    );
    // Network sizes, in a training config and in a checkpoint's config.json.
    let data = d.join("data");
    gen_glyphs(&data, 1, 2000);
    for (cfg, says) in [
        (
            r#"{"decoder": {"dim": 2, "hidden": 100000}}"#,
            "hidden = 100000",
        ),
        (
            r#"{"decoder": {"dim": 2, "hidden": 1000000000}}"#,
            "hidden = 1000000000",
        ),
        (
            r#"{"decoder": {"dim": 2, "latent": 100000000}}"#,
            "latent = 100000000",
        ),
        (
            r#"{"decoder": {"dim": 2, "layers": 100000}}"#,
            "layers = 100000",
        ),
        (
            r#"{"samples_per_shape": 1000000000}"#,
            "samples_per_shape = 1000000000",
        ),
    ] {
        let c = write(&d, "config.json", cfg);
        refused(&train_args(&data, &d.join("run"), &c), says);
    }
    let fake = d.join("fake-run");
    write(
        &fake,
        "config.json",
        r#"{"decoder": {"dim": 2, "latent": 32, "hidden": 1000000000, "layers": 4}}"#,
    );
    write(
        &fake,
        "latest.json",
        r#"{"epoch": 1, "dir": "epoch-000001"}"#,
    );
    std::fs::create_dir_all(fake.join("epoch-000001")).unwrap();
    refused(
        &[
            "probe",
            "--model",
            s(&fake),
            "--shape",
            "0",
            "--point",
            "0,0",
        ],
        "hidden = 1000000000",
    );
    // A config without decoder.dim takes the dataset's dimension (the README says
    // every field is optional).
    let c = write(
        &d,
        "config.json",
        r#"{"epochs": 1, "decoder": {"hidden": 16, "layers": 2}}"#,
    );
    let o2 = ok(&train_args(&data, &d.join("nodim"), &c));
    assert!(o2.contains("trained 1 epoch in"), "{o2}");
    let saved = json(&std::fs::read_to_string(d.join("nodim/config.json")).unwrap());
    assert_eq!(saved["decoder"]["dim"], 2);
    assert_eq!(saved["decoder"]["hidden"], 16);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn model_files_that_would_overflow_or_give_nan_are_refused() {
    let d = tmp("hostile-models");
    let sum = write(&d, "sum.json", &sphere_model(&vec!["r"; 9001].join("+")));
    let nested = write(
        &d,
        "nested.json",
        &sphere_model(&format!("{}r{}", "(".repeat(10_000), "+0)".repeat(10_000))),
    );
    for m in [&sum, &nested] {
        refused(
            &["probe", "--model", m, "--point", "0.5,0,0"],
            "the limit on the expression length",
        );
        refused(
            &[
                "mesh",
                "--model",
                m,
                "--resolution",
                "16",
                "--out",
                s(&d.join("m.obj")),
            ],
            "expression length",
        );
    }
    let deep = write(&d, "deep.json", &sphere_model(&vec!["r"; 100].join("+")));
    refused(
        &["probe", "--model", &deep, "--point", "0.5,0,0"],
        "expression nesting depth",
    );
    for (radius, says) in [("r/0", "`(r / 0)` is inf"), ("sqrt(0-r)", "is NaN")] {
        let m = write(&d, "nan.json", &sphere_model(radius));
        refused(
            &["probe", "--model", &m, "--point", "0.5,0,0", "--json"],
            says,
        );
    }
    let zero = serde_json::json!({"name": "z", "dim": 3, "params": [],
        "shape": {"op": "scale", "by": [0], "child": {"op": "sphere", "radius": 0.5}}});
    let m = write(&d, "zero.json", &zero.to_string());
    refused(
        &["probe", "--model", &m, "--point", "0.5,0,0"],
        "a `scale` by 0",
    );
    // What the README documents: exp and ln, and a scalar scale factor.
    let m = write(&d, "exp.json", &sphere_model("exp(ln(r))"));
    let v = json(&ok(&[
        "probe", "--model", &m, "--point", "0.5,0,0", "--json",
    ]));
    assert!(
        v["points"][0]["value"].as_f64().unwrap().abs() < 1e-6,
        "{v}"
    );
    let two = serde_json::json!({"name": "two", "dim": 3, "params": [],
        "shape": {"op": "scale", "by": 2, "child": {"op": "sphere", "radius": 0.25}}});
    let m = write(&d, "two.json", &two.to_string());
    let v = json(&ok(&[
        "probe", "--model", &m, "--point", "0.5,0,0", "--json",
    ]));
    assert!(
        v["points"][0]["value"].as_f64().unwrap().abs() < 1e-6,
        "{v}"
    );
    // A polygon of 3,000 vertices took 30 s and 555 MB in `probe`.
    let ring: Vec<[f64; 2]> = (0..3000)
        .map(|i| {
            let a = i as f64 / 3000.0 * std::f64::consts::TAU;
            [0.5 * a.cos(), 0.5 * a.sin()]
        })
        .collect();
    let poly = serde_json::json!({"name": "p", "dim": 2, "params": [], "shape": {"op": "polygon", "points": ring}});
    let m = write(&d, "poly.json", &poly.to_string());
    refused(
        &["probe", "--model", &m, "--point", "0.5,0"],
        "`polygon` points = 3000 is outside 3..=512",
    );
    refused(
        &[
            "probe",
            "--model",
            "circle",
            "--param",
            "radius=0.3",
            "--param",
            "radius=0.4",
            "--point",
            "0.5,0",
        ],
        "`radius` is given twice",
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn edits_are_bounded_and_their_numbers_are_right_or_refused() {
    let d = tmp("hostile-edits");
    let out = s(&d.join("out")).to_string();
    let drag = |terms: &str, solver: &str| {
        format!(
            r#"{{"constraints": [{{"kind": "drag", "source": [0.5, 0], "target": [0.6, 0], "terms": {terms}}}], "solver": {solver}}}"#
        )
    };
    let edit = |spec: &str, model: &str| {
        let p = write(&d, "spec.json", spec);
        vec![
            "edit".to_string(),
            "--model".into(),
            model.into(),
            "--spec".into(),
            p,
            "--out".into(),
            out.clone(),
        ]
    };
    for (spec, says) in [
        (
            drag("{}", r#"{"iterations": 1000000000}"#),
            "`solver.iterations` iterations = 1000000000",
        ),
        (
            drag("{}", r#"{"steps": 1000000000}"#),
            "`solver.steps` steps = 1000000000",
        ),
        (
            drag("{}", r#"{"iterations": 100000, "steps": 100}"#),
            "iterations × steps = 10000000",
        ),
        (
            drag(r#"{"level_set": 1e308}"#, "{}"),
            "weight must be a number in 0..=1e6, not 1e308",
        ),
    ] {
        refused(&strs(&edit(&spec, "circle")), says);
    }
    let many = format!(
        r#"{{"constraints": [{}]}}"#,
        vec![r#"{"kind": "drag", "source": [0.5, 0], "target": [0.6, 0]}"#; 5000].join(",")
    );
    refused(
        &strs(&edit(&many, "circle")),
        "number of constraints = 5000",
    );
    // A learning rate that makes the energy worse: the best iterate is kept, and said so.
    let o = run(&strs(&edit(
        &drag(
            "{}",
            r#"{"method": "adam", "learning_rate": 1e6, "iterations": 200}"#,
        ),
        "circle",
    )));
    assert!(o.status.success());
    // The summary carries the report's notes.
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(
        said.contains("note: ") && said.contains("kept the best iterate"),
        "{said}"
    );
    let report = json(&std::fs::read_to_string(d.join("out/report.json")).unwrap());
    let (before, after) = (
        report["energy_before"].as_f64().unwrap(),
        report["energy_after"].as_f64().unwrap(),
    );
    assert!(after <= before, "E {before} -> {after}");
    // A long edit's energy trace is decimated to at most 1,000 entries.
    ok(&strs(&edit(
        &drag("{}", r#"{"method": "adam", "iterations": 50000}"#),
        "circle",
    )));
    let report = json(&std::fs::read_to_string(d.join("out/report.json")).unwrap());
    let trace = report["energy_trace"].as_array().unwrap().len();
    let every = report["energy_trace_every"].as_u64().unwrap() as usize;
    assert!(
        trace <= 1000 && trace * every >= 50000 - every,
        "{trace} entries, every {every}"
    );
    // A square: a source 0.002 off is projected exactly onto the edge, one on the
    // edge (|∇f| = 0 there) is moved beside it, and the pin at a circle's centre
    // states its real distance.
    let square = serde_json::json!({"name": "sq", "dim": 2,
        "params": [{"name": "s", "default": 0.3, "min": 0.1, "max": 0.6}],
        "shape": {"op": "polygon", "points": [["-s", "-s"], ["s", "-s"], ["s", "s"], ["-s", "s"]]}});
    let sq = write(&d, "square.json", &square.to_string());
    for x in ["0.302", "0.3"] {
        let spec = format!(
            r#"{{"constraints": [{{"kind": "drag", "source": [{x}, 0], "target": [0.4, 0]}}]}}"#
        );
        let o = run(&strs(&edit(&spec, &sq)));
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let r = json(&std::fs::read_to_string(d.join("out/report.json")).unwrap());
        let src = r["constraints"][0]["source"][0].as_f64().unwrap();
        assert!((src - 0.3).abs() < 1e-6, "source {src}");
        let s_after = r["theta"][0].as_f64().unwrap();
        assert!((s_after - 0.4).abs() < 1e-3, "s = {s_after}");
    }
    let fixed = serde_json::json!({"name": "fixed", "dim": 2, "params": [],
        "shape": {"op": "polygon", "points": [[-0.3, -0.3], [0.3, -0.3], [0.3, 0.3], [-0.3, 0.3]]}});
    let fixed = write(&d, "fixed.json", &fixed.to_string());
    let spec = r#"{"constraints": [{"kind": "drag", "source": [0.302, 0], "target": [0.4, 0]}]}"#;
    refused(&strs(&edit(spec, &fixed)), "the model has no parameters");
    let pin = r#"{"constraints": [{"kind": "pin", "point": [0, 0]}, {"kind": "drag", "source": [0.5, 0], "target": [0.6, 0]}]}"#;
    let err = refused(&strs(&edit(pin, "circle")), "about |f| = 0.5000 away");
    assert!(!err.contains("e29"), "{err}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn outputs_never_clobber_special_files_links_or_inputs() {
    let d = tmp("hostile-files");
    std::fs::create_dir_all(&d).unwrap();
    let mesh = |out: &Path| {
        vec!["mesh", "--model", "sphere", "--resolution", "16", "--out"]
            .into_iter()
            .map(String::from)
            .chain([s(out).to_string()])
            .collect::<Vec<_>>()
    };
    // A pipe stands for `/dev/full`, which was replaced by a regular file.
    let fifo = d.join("fifo");
    assert!(
        Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    refused(
        &strs(&mesh(&fifo)),
        "not a regular file; refusing to replace it",
    );
    assert!(!std::fs::symlink_metadata(&fifo).unwrap().is_file());
    refused(&strs(&mesh(&d)), "is a directory");
    // A link is written through: the link stays, its target gets the mesh.
    std::os::unix::fs::symlink("real.obj", d.join("link.obj")).unwrap();
    ok(&strs(&mesh(&d.join("link.obj"))));
    assert!(
        std::fs::symlink_metadata(d.join("link.obj"))
            .unwrap()
            .file_type()
            .is_symlink()
    );
    assert!(
        std::fs::read_to_string(d.join("real.obj"))
            .unwrap()
            .contains("\nf ")
    );
    // An output that is the command's input.
    std::fs::copy(meshes().join("spot.obj"), d.join("in.obj")).unwrap();
    let before = std::fs::read(d.join("in.obj")).unwrap();
    refused(
        &[
            "mesh",
            "--model",
            s(&d.join("in.obj")),
            "--resolution",
            "16",
            "--out",
            s(&d.join("in.obj")),
        ],
        "is the input",
    );
    assert_eq!(std::fs::read(d.join("in.obj")).unwrap(), before);
    let edit_dir = d.join("edit");
    let spec = write(
        &edit_dir,
        "report.json",
        r#"{"constraints": [{"kind": "drag", "source": [0.5, 0], "target": [0.6, 0]}]}"#,
    );
    refused(
        &[
            "edit",
            "--model",
            "circle",
            "--spec",
            &spec,
            "--out",
            s(&edit_dir),
        ],
        "is the input",
    );
    // A write that fails says so (it said "cannot read").
    refused(
        &[
            "mesh",
            "--model",
            "sphere",
            "--resolution",
            "16",
            "--out",
            "/nonexistent/dir/x.obj",
        ],
        "cannot write",
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn corrupt_or_escaping_checkpoints_and_datasets_are_named() {
    let d = tmp("hostile-data");
    let data = d.join("data");
    gen_glyphs(&data, 2, 2000);
    let m = json(&std::fs::read_to_string(data.join("manifest.json")).unwrap());
    assert!(
        m["shapes"][0]["crc32"].is_u64(),
        "the manifest records checksums: {m}"
    );
    let cfg = write(
        &d,
        "config.json",
        r#"{"epochs": 2, "decoder": {"hidden": 16, "layers": 2}}"#,
    );
    let run_dir = d.join("run");
    ok(&train_args(&data, &run_dir, &cfg));
    let probe = [
        "probe",
        "--model",
        s(&run_dir),
        "--shape",
        "0",
        "--point",
        "0.1,0.2",
    ];
    ok(&probe);
    let epoch = run_dir.join("epoch-000002");
    let state = json(&std::fs::read_to_string(epoch.join("state.json")).unwrap());
    assert!(state["files"]["decoder.bpk"].is_u64(), "{state}");
    // One flipped byte in the weights loaded without complaint before.
    let bpk = epoch.join("decoder.bpk");
    let good = std::fs::read(&bpk).unwrap();
    let mut bad = good.clone();
    let k = bad.len() - 17;
    bad[k] ^= 0x40;
    std::fs::write(&bpk, &bad).unwrap();
    let err = refused(&probe, "corrupt: its checksum");
    assert!(err.contains("decoder.bpk"), "{err}");
    std::fs::write(&bpk, &good).unwrap();
    // latest.json may only name a directory of the run.
    let latest = std::fs::read_to_string(run_dir.join("latest.json")).unwrap();
    std::fs::write(
        run_dir.join("latest.json"),
        r#"{"epoch": 2, "dir": "/etc"}"#,
    )
    .unwrap();
    refused(&probe, "a checkpoint is a directory inside the run");
    std::fs::write(run_dir.join("latest.json"), latest).unwrap();
    ok(&probe);
    // Manifests: entries outside the directory, twice, or with wrong counts.
    let manifest = std::fs::read_to_string(data.join("manifest.json")).unwrap();
    let train = |says: &str| {
        refused(&train_args(&data, &d.join("run2"), &cfg), says);
    };
    let mut m: serde_json::Value = json(&manifest);
    m["shapes"][1]["file"] = "../other/x.npz".into();
    std::fs::write(data.join("manifest.json"), m.to_string()).unwrap();
    train("is not a file name in the dataset's directory");
    let mut m: serde_json::Value = json(&manifest);
    m["shapes"][1] = m["shapes"][0].clone();
    std::fs::write(data.join("manifest.json"), m.to_string()).unwrap();
    train("is listed twice");
    let mut m: serde_json::Value = json(&manifest);
    m["shapes"][0]["crc32"] = serde_json::Value::Null;
    m["shapes"][0]["pos"] = (m["shapes"][0]["pos"].as_u64().unwrap() - 1).into();
    std::fs::write(data.join("manifest.json"), m.to_string()).unwrap();
    train("the manifest says");
    std::fs::write(data.join("manifest.json"), &manifest).unwrap();
    // A truncated sample file is noticed: training names it, `gen` regenerates it.
    let npz = data.join("glyph_0001.npz");
    let whole = std::fs::read(&npz).unwrap();
    std::fs::write(&npz, &whole[..whole.len() / 2]).unwrap();
    let err = refused(&train_args(&data, &d.join("run3"), &cfg), "corrupt");
    assert!(err.contains("glyph_0001.npz"), "{err}");
    let o = gen_glyphs(&data, 2, 2000);
    assert!(o.contains("(1 new"), "{o}");
    assert_eq!(
        std::fs::read(&npz).unwrap(),
        whole,
        "regenerated byte for byte"
    );
    // A single open triangle has no inside: no dataset, rather than one of 0 inside samples.
    let tri = write(&d, "tri.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
    refused(
        &[
            "gen",
            "mesh",
            &tri,
            "--samples",
            "1000",
            "--out",
            s(&d.join("tri")),
        ],
        "no sample is inside",
    );
    let huge = write(
        &d,
        "huge.obj",
        "v 0 0 0\nv 1e30 0 0\nv 0 1e30 0\nv 0 0 1e30\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n",
    );
    refused(
        &[
            "gen",
            "mesh",
            &huge,
            "--samples",
            "1000",
            "--out",
            s(&d.join("huge")),
        ],
        "beyond ±1e18",
    );
    let vonly = write(&d, "vonly.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n");
    refused(
        &[
            "gen",
            "mesh",
            &vonly,
            "--samples",
            "1000",
            "--out",
            s(&d.join("vonly")),
        ],
        "3 vertices but no faces",
    );
    let _ = std::fs::remove_dir_all(&d);
}

/// Threads and resident memory of a process, from /proc.
fn threads_and_rss(pid: u32) -> (usize, usize) {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let field = |name: &str| {
        status
            .lines()
            .find_map(|l| l.strip_prefix(name))
            .map(|v| v.trim().trim_end_matches(" kB").parse::<usize>().unwrap())
            .unwrap()
    };
    (field("Threads:"), field("VmRSS:") / 1024)
}

#[test]
fn the_studio_holds_its_limits_under_load() {
    let st = Studio::start(&["--model", "circle"]);
    let pid = st.child.id();
    // 100 sessions: 32 open, then 503s (no idle session may be replaced yet).
    let mut ids = Vec::new();
    let mut refusals = 0;
    for _ in 0..100 {
        let (status, body) = st.call("POST", "/api/sessions", None);
        match status {
            200 => ids.push(json(&body)["session"].as_str().unwrap().to_string()),
            503 => {
                refusals += 1;
                assert!(body.contains("sessions open"), "{body}");
            }
            other => panic!("POST /api/sessions: {other} {body}"),
        }
    }
    assert_eq!((ids.len(), refusals), (32, 68));
    // 50 long edits at once, from 50 threads: 4 run, the others are told to wait.
    let edit = r#"{"spec": {"constraints": [{"kind": "drag", "source": [0.5, 0], "target": [0.7, 0]}], "solver": {"method": "adam", "iterations": 200000}}}"#;
    let statuses: Vec<u16> = std::thread::scope(|sc| {
        let handles: Vec<_> = (0..50)
            .map(|k| {
                let (st, id) = (&st, ids[k % ids.len()].clone());
                sc.spawn(move || {
                    st.call("POST", &format!("/api/sessions/{id}/edit"), Some(edit))
                        .0
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let accepted = statuses.iter().filter(|s| **s == 202).count();
    assert!((1..=4).contains(&accepted), "{statuses:?}");
    assert!(
        statuses.iter().all(|s| matches!(s, 202 | 409 | 503)),
        "{statuses:?}"
    );
    assert!(statuses.contains(&503), "{statuses:?}");
    // The server still answers quickly, with bounded threads and memory.
    let t = std::time::Instant::now();
    let (status, _) = st.call("GET", "/api/model", None);
    assert_eq!(status, 200);
    assert!(t.elapsed().as_secs_f64() < 5.0, "{:?}", t.elapsed());
    let (threads, rss_mb) = threads_and_rss(pid);
    assert!(
        threads < 64 && rss_mb < 1024,
        "{threads} threads, {rss_mb} MB"
    );
    // A busy session is never the one evicted: its state is still there.
    for id in &ids {
        let (status, _) = st.call("GET", &format!("/api/sessions/{id}"), None);
        assert_eq!(status, 200, "session {id}");
        st.call("DELETE", &format!("/api/sessions/{id}/job"), None);
    }
}

#[test]
fn the_readme_lists_every_limit_as_the_code_has_it() {
    let readme = std::fs::read_to_string(repo().join("docs/limits.md")).unwrap();
    for l in idrag_limits::ALL {
        let row = format!("| {} | {}..={} |", l.what, l.min, l.max);
        assert!(readme.contains(&row), "docs/limits.md lacks `{row}`");
    }
}

#[test]
fn eval_scores_a_dataset_drawn_from_a_model_file() {
    // Issue 15: `eval` knew only the built-in families, so a dataset made with
    // `gen model --model FILE.json` could not be evaluated; the manifest now keeps
    // the model file.
    let d = tmp("eval-model-file");
    let disc = serde_json::json!({"name": "disc", "dim": 2,
        "params": [{"name": "r", "default": 0.5, "min": 0.3, "max": 0.7}],
        "shape": {"op": "circle", "radius": "r"}});
    let m = write(&d, "disc.json", &disc.to_string());
    let data = d.join("data");
    ok(&[
        "gen",
        "model",
        "--model",
        &m,
        "--count",
        "2",
        "--samples",
        "4000",
        "--out",
        s(&data),
    ]);
    let manifest = json(&std::fs::read_to_string(data.join("manifest.json")).unwrap());
    assert_eq!(manifest["model"]["name"], "disc");
    let cfg = write(
        &d,
        "config.json",
        r#"{"epochs": 30, "decoder": {"hidden": 32, "layers": 2}, "checkpoint_every": 30}"#,
    );
    let run_dir = d.join("run");
    ok(&train_args(&data, &run_dir, &cfg));
    let v = json(&ok(&[
        "eval",
        "--checkpoint",
        s(&run_dir),
        "--resolution",
        "64",
        "--json",
    ]));
    let iou = v["train_mean"].as_f64().unwrap();
    // A small decoder after 30 epochs: a rough disc, but a number that means
    // something; a perfect 1 would be the truth compared with itself.
    assert!(iou > 0.5 && iou < 0.999, "{v}");
    let _ = std::fs::remove_dir_all(&d);
}

// ---- Hostile input, round two (issue 26) ------------------------------------------

/// A model file of one shape (`m BODY` in the issue).
fn model_of(dir: &Path, name: &str, dim: u8, shape: serde_json::Value) -> String {
    let m = serde_json::json!({"name": "m", "description": "m", "dim": dim, "params": [], "shape": shape});
    write(dir, &format!("{name}.json"), &m.to_string())
}

/// `idrag mesh` of a model file by `method` at `resolution`: the mesh (3D) and the
/// command's output.
fn meshed(model: &str, method: &str, resolution: usize, out: &Path) -> (Mesh, String) {
    let res = resolution.to_string();
    let o = run(&[
        "mesh",
        "--model",
        model,
        "--method",
        method,
        "--resolution",
        &res,
        "--out",
        s(out),
    ]);
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "mesh {model} {method}: {err}");
    let (m, _) = Mesh::load_obj(out).unwrap();
    (m, String::from_utf8_lossy(&o.stdout).to_string() + &err)
}

#[test]
fn the_adaptive_mesher_equals_the_dense_one_on_steep_warps() {
    let d = tmp("hostile2-warps");
    let bx = |h: [f64; 3]| serde_json::json!({"op": "box", "half": h});
    // The issue's cases at its resolutions (twist 40 at the default 128³: Hausdorff
    // 0.23; twist 60 at 256³: 33 components against 1; ...).
    let cases = [
        (
            "twist",
            128,
            serde_json::json!({"op": "twist", "k": 40, "child": bx([0.8, 0.8, 0.02])}),
        ),
        (
            "twist60",
            256,
            serde_json::json!({"op": "twist", "k": 60, "child": bx([0.8, 0.8, 0.02])}),
        ),
        (
            "bend",
            256,
            serde_json::json!({"op": "bend", "k": 60, "child": bx([0.8, 0.02, 0.3])}),
        ),
        (
            "shear",
            256,
            serde_json::json!({"op": "union", "children": [
                {"op": "sphere", "radius": 0.3},
                {"op": "shear", "k": 50, "child": {"op": "translate", "by": [0.5, 0.5, 0], "child": {"op": "sphere", "radius": 0.2}}}]}),
        ),
        (
            "fin",
            256,
            serde_json::json!({"op": "union", "children": [
                bx([0.4, 0.4, 0.4]),
                {"op": "translate", "by": [0, 0.6, 0], "child": {"op": "twist", "k": 12, "child": bx([0.5, 0.2, 0.01])}}]}),
        ),
    ];
    for (name, res, shape) in cases {
        let model = model_of(&d, name, 3, shape);
        let (dense, dense_said) =
            meshed(&model, "dense", res, &d.join(format!("{name}-dense.obj")));
        let (adaptive, said) = meshed(&model, "adaptive", res, &d.join(format!("{name}.obj")));
        assert!(said.contains("Proven"), "{name}: {said}");
        assert!(!said.contains("warning"), "{name}: {said}");
        assert!(said.contains(", watertight"), "{name}: {said}");
        assert!(dense_said.contains(", watertight"), "{name}: {dense_said}");
        assert_eq!(adaptive.components(), dense.components(), "{name}");
        let faces = adaptive.faces.len() as f64 / dense.faces.len() as f64;
        assert!((faces - 1.0).abs() <= 0.01, "{name}: faces {faces}");
        let c = idrag_mesh::chamfer(
            &adaptive,
            &dense,
            idrag_mesh::Sampling {
                samples: 20_000,
                seed: 1,
            },
        )
        .chamfer_l1;
        assert!(c <= 1e-4, "{name}: Chamfer {c}");
    }
    // 2D: a bend of 60 on a thin rectangle (310 segments against 612 before).
    let model = model_of(
        &d,
        "bend2",
        2,
        serde_json::json!({"op": "bend", "k": 60, "child": {"op": "rect", "half": [0.8, 0.02]}}),
    );
    let segments = |method: &str| {
        let out = d.join(format!("bend2-{method}.obj"));
        ok(&[
            "mesh",
            "--model",
            &model,
            "--method",
            method,
            "--resolution",
            "256",
            "--out",
            s(&out),
        ]);
        std::fs::read_to_string(&out)
            .unwrap()
            .lines()
            .filter(|l| l.starts_with("l "))
            .count()
    };
    assert_eq!(segments("adaptive"), segments("dense"));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn negative_scales_mirror_and_a_zero_scale_is_refused() {
    let d = tmp("hostile2-scale");
    let ball = serde_json::json!({"op": "sphere", "radius": 0.5});
    for (name, by, want) in [
        ("axes", serde_json::json!([1, -1, 1]), 0.4),
        ("uniform", serde_json::json!(-0.5), 0.65),
    ] {
        let model = model_of(
            &d,
            name,
            3,
            serde_json::json!({"op": "scale", "by": by, "child": ball}),
        );
        let out = ok(&["probe", "--model", &model, "--point", "0.9,0,0"]);
        let value: f64 = out
            .lines()
            .find_map(|l| l.trim().strip_prefix("value"))
            .unwrap()
            .trim()
            .parse()
            .unwrap();
        assert!(
            (value - want).abs() < 1e-5,
            "{name}: f(0.9, 0, 0) = {value}"
        );
    }
    let model = model_of(
        &d,
        "zero",
        3,
        serde_json::json!({"op": "scale", "by": 0, "child": ball}),
    );
    refused(
        &["mesh", "--model", &model, "--out", s(&d.join("z.obj"))],
        "`scale` by 0",
    );
    let _ = std::fs::remove_dir_all(&d);
}

/// Waits for `child` at most `secs` seconds; kills it and fails if it hangs.
fn finishes(mut child: std::process::Child, secs: u64, what: &str) -> std::process::Output {
    let t = std::time::Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t.elapsed().as_secs() >= secs {
            let _ = child.kill();
            panic!("{what} hung for {secs} s");
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    child.wait_with_output().unwrap()
}

#[test]
fn inputs_are_never_written_through_links_locks_or_half_bundles() {
    let d = tmp("hostile2-inputs");
    let data = d.join("data");
    gen_glyphs(&data, 2, 1000);
    let cfg = write(
        &d,
        "cfg.json",
        r#"{"epochs": 2, "decoder": {"hidden": 16, "layers": 2}}"#,
    );
    let cfg_text = std::fs::read_to_string(&cfg).unwrap();
    // A run whose config.json is a link to the user's config: it stays untouched.
    let run_dir = d.join("run");
    std::fs::create_dir_all(&run_dir).unwrap();
    std::os::unix::fs::symlink(&cfg, run_dir.join("config.json")).unwrap();
    let train = |extra: &[&str]| {
        let mut a = vec!["train", "--data", s(&data), "--out", s(&run_dir)];
        a.extend_from_slice(extra);
        a.into_iter().map(String::from).collect::<Vec<_>>()
    };
    ok(&strs(&train(&["--config", &cfg])));
    assert_eq!(std::fs::read_to_string(&cfg).unwrap(), cfg_text);
    assert!(
        !std::fs::symlink_metadata(run_dir.join("config.json"))
            .unwrap()
            .file_type()
            .is_symlink()
    );
    // Export through a link to the checkpoint's own weights.
    let decoder = run_dir.join("epoch-000002").join("decoder.bpk");
    let weights = std::fs::read(&decoder).unwrap();
    let link = d.join("x.npz");
    std::os::unix::fs::symlink(&decoder, &link).unwrap();
    refused(
        &[
            "export",
            "--checkpoint",
            s(&run_dir),
            "--out",
            s(&link),
            "--force",
        ],
        "is the input",
    );
    assert_eq!(std::fs::read(&decoder).unwrap(), weights);
    // A run being trained (its lock names a running process: this test) is refused.
    let lock = run_dir.join("train.lock");
    std::fs::write(&lock, std::process::id().to_string()).unwrap();
    let err = refused(
        &strs(&train(&["--resume", "--epochs", "4"])),
        "is being trained by process",
    );
    assert!(err.contains(&std::process::id().to_string()), "{err}");
    // A stale lock (a killed trainer's) is taken over.
    std::fs::write(&lock, "4000000000").unwrap();
    refused(
        &strs(&train(&["--resume", "--epochs", "1"])),
        "has trained 2 epochs",
    );
    assert_eq!(
        json(&std::fs::read_to_string(run_dir.join("config.json")).unwrap())["epochs"],
        2,
        "a refused resume leaves config.json as it was"
    );
    let other = write(
        &d,
        "other.json",
        r#"{"epochs": 4, "decoder": {"hidden": 32, "layers": 2}}"#,
    );
    refused(
        &strs(&train(&["--resume", "--config", &other])),
        "decoder.hidden: 16 → 32",
    );
    // An option given to a resume is compared with the run's own config, not with
    // the defaults: only the seed differs.
    let err = refused(&strs(&train(&["--resume", "--seed", "5"])), "seed: ");
    let differ = err.split("(the run's → given): ").nth(1).unwrap_or("");
    assert!(
        differ.trim().starts_with("seed: ") && !differ.contains(", "),
        "{err}"
    );
    // A pipe or a directory where the lock goes is refused at once, and left.
    let _ = std::fs::remove_file(&lock);
    std::fs::create_dir(&lock).unwrap();
    refused(
        &strs(&train(&["--resume", "--epochs", "4"])),
        "has a directory at",
    );
    assert!(lock.is_dir());
    std::fs::remove_dir(&lock).unwrap();
    let made = Command::new("mkfifo").arg(&lock).status();
    if made.is_ok_and(|s| s.success()) {
        let child = Command::new(env!("CARGO_BIN_EXE_idrag"))
            .args(strs(&train(&["--resume", "--epochs", "4"])))
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let out = finishes(child, 60, "a resume whose lock is a pipe");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("has a pipe, device or socket at"), "{err}");
        std::fs::remove_file(&lock).unwrap();
    }
    // Two trainers at once: the second is refused while the first runs.
    let long = write(
        &d,
        "long.json",
        r#"{"epochs": 400, "decoder": {"hidden": 16, "layers": 2}}"#,
    );
    let first = Command::new(env!("CARGO_BIN_EXE_idrag"))
        .args(train_args(&data, &d.join("rc"), &long))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t = std::time::Instant::now();
    while !d.join("rc").join("train.lock").exists() && t.elapsed().as_secs() < 30 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    refused(
        &train_args(&data, &d.join("rc"), &cfg),
        "is being trained by process",
    );
    let mut first = first;
    let _ = first.kill();
    let _ = first.wait();
    // The checkpoint's config and pointer are checked against what it was trained with.
    let probe = [
        "probe",
        "--model",
        s(&run_dir),
        "--shape",
        "0",
        "--point",
        "0.1,0.2",
    ];
    ok(&probe);
    let config = std::fs::read_to_string(run_dir.join("config.json")).unwrap();
    std::fs::write(
        run_dir.join("config.json"),
        config.replace("\"omega0\": 30.0", "\"omega0\": 31.0"),
    )
    .unwrap();
    refused(
        &probe,
        "differs from the one this checkpoint was trained with",
    );
    std::fs::write(run_dir.join("config.json"), &config).unwrap();
    let latest = std::fs::read_to_string(run_dir.join("latest.json")).unwrap();
    std::fs::write(
        run_dir.join("latest.json"),
        latest.replace("\"epoch\": 2", "\"epoch\": 7"),
    )
    .unwrap();
    refused(&probe, "names epoch 7");
    std::fs::write(run_dir.join("latest.json"), &latest).unwrap();
    ok(&probe);
    // An edit that fails midway (a file-size limit, met by after.obj) leaves the old
    // bundle whole and no staging directory behind.
    let out = d.join("bundle");
    let edit = |cx: f64, limit: &str| {
        let spec = write(
            &d,
            "edit.json",
            &format!(
                r#"{{"constraints": [{{"kind": "drag", "source": [{}, 0, 0], "target": [{}, 0, 0]}}]}}"#,
                cx + 0.5,
                cx + 0.55
            ),
        );
        let cmd = format!(
            "ulimit -f {limit}; exec {} edit --model sphere --param cx={cx} --spec {spec} --out {} --resolution 128",
            env!("CARGO_BIN_EXE_idrag"),
            s(&out)
        );
        Command::new("sh").args(["-c", &cmd]).output().unwrap()
    };
    let first = edit(0.0, "unlimited");
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let files = [
        "report.json",
        "result.json",
        "before.png",
        "after.png",
        "after.obj",
    ];
    let before: Vec<Vec<u8>> = files
        .iter()
        .map(|f| std::fs::read(out.join(f)).unwrap())
        .collect();
    let failed = edit(0.1, "400");
    assert_eq!(failed.status.code(), Some(1), "{:?}", failed.status);
    let err = String::from_utf8_lossy(&failed.stderr);
    assert!(err.contains("File too large"), "{err}");
    for (f, want) in files.iter().zip(&before) {
        assert_eq!(&std::fs::read(out.join(f)).unwrap(), want, "{f} changed");
    }
    let left: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().to_string())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn faults_are_messages_and_leave_no_temporaries() {
    let d = tmp("hostile2-faults");
    std::fs::create_dir_all(&d).unwrap();
    // A file-size limit: an error naming the file (it was SIGXFSZ, exit 153, silent).
    let cmd = format!(
        "ulimit -f 100; exec {} mesh --model table --resolution 256 --out {}",
        env!("CARGO_BIN_EXE_idrag"),
        s(&d.join("big.obj"))
    );
    let o = Command::new("sh").args(["-c", &cmd]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{:?}: {err}", o.status);
    assert!(
        err.contains("big.obj") && err.contains("File too large"),
        "{err}"
    );
    // Training too: the error names the checkpoint file, and no half checkpoint stays.
    let data = d.join("data");
    gen_glyphs(&data, 2, 1000);
    let cfg = write(
        &d,
        "cfg.json",
        r#"{"epochs": 2, "decoder": {"hidden": 64, "layers": 3}}"#,
    );
    let cmd = format!(
        "ulimit -f 20; exec {} train --data {} --config {cfg} --out {}",
        env!("CARGO_BIN_EXE_idrag"),
        s(&data),
        s(&d.join("run"))
    );
    let o = Command::new("sh").args(["-c", &cmd]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{:?}: {err}", o.status);
    assert!(
        err.contains(".bpk") && err.contains("File too large"),
        "{err}"
    );
    let left: Vec<String> = std::fs::read_dir(d.join("run"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().to_string())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
    // A killed writer's temporary is swept by the next write there; none is left.
    std::fs::write(d.join(".good.obj.tmp4000000000"), "partial").unwrap();
    ok(&[
        "mesh",
        "--model",
        "sphere",
        "--resolution",
        "16",
        "--out",
        s(&d.join("good.obj")),
    ]);
    let names: Vec<String> = std::fs::read_dir(&d)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().to_string())
        .filter(|n| n != "data" && n != "run" && n != "cfg.json")
        .collect();
    assert!(names.iter().all(|n| !n.contains(".tmp")), "{names:?}");
    // A pipe where a model, an edit file or a checkpoint file should be: refused, not
    // a hang.
    let fifo = d.join("m.json");
    assert!(
        Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    let spawn = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_idrag"))
            .args(args)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap()
    };
    for args in [
        vec!["mesh", "--model", s(&fifo), "--out", "x.obj"],
        vec![
            "edit",
            "--model",
            "circle",
            "--spec",
            s(&fifo),
            "--out",
            s(&d.join("e")),
        ],
    ] {
        let o = finishes(spawn(&args), 20, &format!("{args:?}"));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        assert!(err.contains("not a regular file"), "{args:?}: {err}");
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn training_and_edits_refuse_what_can_only_go_wrong() {
    let d = tmp("hostile2-train");
    let data = d.join("data");
    gen_glyphs(&data, 2, 1000);
    let train = |cfg: &str, says: &str| {
        let c = write(&d, "c.json", cfg);
        refused(&train_args(&data, &d.join("run"), &c), says)
    };
    train(r#"{"code_reg": -1}"#, "code_reg = -1 is outside");
    train(
        r#"{"decoder": {"omega0": 1e39}}"#,
        "omega0 = 1e39 is outside",
    );
    // A divergent run stops before the checkpoint it would corrupt (it kept epoch 1,
    // weights 0 and biases 1e9, as "the last good checkpoint").
    let err = train(
        r#"{"epochs": 3, "checkpoint_every": 1, "lr_weights": 1e9, "decoder": {"hidden": 16, "layers": 2}}"#,
        "training diverged at epoch 1: a weight or code reached 1e9",
    );
    assert!(err.contains("checkpoint was written yet"), "{err}");
    assert!(!d.join("run").join("latest.json").exists());
    // Edits that can change nothing, or tilt by no number of degrees.
    for (edit, says) in [
        (
            r#"{"constraints": [{"kind": "drag", "source": [0.5, 0], "target": [0.6, 0], "terms": {"level_set": 0}}]}"#,
            "every weight is 0",
        ),
        (
            r#"{"constraints": [{"kind": "floating", "point": [0.5, 0]}, {"kind": "drag", "source": [-0.5, 0], "target": [-0.6, 0]}]}"#,
            "this floating point does nothing",
        ),
        (
            r#"{"constraints": [{"kind": "drag", "source": [0.5, 0], "target": [0.6, 0], "terms": {"tilt": {"weight": 1, "angle_deg": 1e308}}}]}"#,
            "angle_deg",
        ),
    ] {
        let spec = write(&d, "edit.json", edit);
        refused(
            &[
                "edit",
                "--model",
                "circle",
                "--spec",
                &spec,
                "--out",
                s(&d.join("e")),
            ],
            says,
        );
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// CPU seconds the process has used (user + system, from `/proc`).
fn cpu_seconds(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    let fields: Vec<&str> = stat
        .rsplit_once(')')
        .unwrap()
        .1
        .split_whitespace()
        .collect();
    let ticks: f64 = fields[11].parse::<f64>().unwrap() + fields[12].parse::<f64>().unwrap();
    ticks / 100.0
}

#[test]
fn the_studio_answers_only_its_own_page_and_drops_abandoned_work() {
    let st = Studio::start(&["--model", "vase"]);
    let addr = st.addr.clone();
    let ask = |method: &str, path: &str, headers: &str, body: &str| {
        let req = format!(
            "{method} {path} HTTP/1.1\r\n{headers}Content-Length: {}\r\nConnection: close\r\n\r\n{body}",
            body.len()
        );
        raw_http(&addr, req.as_bytes())
    };
    let host = format!("Host: {addr}\r\n");
    let json_type = "Content-Type: application/json\r\n";
    for (what, method, path, headers, status) in [
        (
            "DNS rebinding",
            "GET",
            "/api/model",
            "Host: evil\r\n".to_string(),
            403,
        ),
        (
            "a cross-site form",
            "POST",
            "/api/sessions",
            format!(
                "{host}Origin: http://evil\r\nContent-Type: application/x-www-form-urlencoded\r\n"
            ),
            403,
        ),
        (
            "a cross-site JSON call",
            "POST",
            "/api/sessions",
            format!("{host}Origin: http://evil.example\r\n{json_type}"),
            403,
        ),
        (
            "a form from no origin",
            "POST",
            "/api/sessions",
            format!("{host}Content-Type: text/plain\r\n"),
            415,
        ),
        ("a wrong method", "PUT", "/api/sessions", host.clone(), 405),
        (
            "a huge session id",
            "GET",
            &format!("/api/sessions/{}", "a".repeat(100_000)),
            host.clone(),
            414,
        ),
        (
            "huge headers",
            "GET",
            "/api/model",
            format!("{host}X-Big: {}\r\n", "b".repeat(40_000)),
            431,
        ),
    ] {
        let (got, body) = ask(method, path, &headers, "");
        assert_eq!(got, status, "{what}: {body}");
        assert!(json(&body)["error"].is_string(), "{what}: {body}");
    }
    let (got, body) = ask(
        "GET",
        "/api/model",
        "Host: localhost:1\r\nOrigin: http://127.0.0.1:1\r\n",
        "",
    );
    assert_eq!(got, 200, "{body}");
    // A half-sent request is closed (408) instead of holding its connection.
    let t = std::time::Instant::now();
    let (got, _) = raw_http(&addr, b"GET /api/model HTTP/1.1\r\nHost: localhost");
    assert_eq!(got, 408);
    assert!(t.elapsed().as_secs_f64() < 20.0, "{:?}", t.elapsed());
    // 24 meshes at the largest resolution, abandoned after half a second: the server
    // stops working on them at once (they kept it at 200 % CPU for minutes).
    let id = st.json("POST", "/api/sessions", None)["session"]
        .as_str()
        .unwrap()
        .to_string();
    std::thread::scope(|sc| {
        for _ in 0..24 {
            let addr = &addr;
            let id = &id;
            sc.spawn(move || {
                use std::io::Write;
                let mut s = std::net::TcpStream::connect(addr).unwrap();
                let req = format!(
                    "GET /api/sessions/{id}/mesh?resolution=256 HTTP/1.1\r\nHost: {addr}\r\n\r\n"
                );
                s.write_all(req.as_bytes()).unwrap();
                std::thread::sleep(std::time::Duration::from_millis(500));
            });
        }
    });
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let pid = st.child.id();
    let c0 = cpu_seconds(pid);
    std::thread::sleep(std::time::Duration::from_secs(2));
    let busy = cpu_seconds(pid) - c0;
    assert!(
        busy < 0.5,
        "the server used {busy:.2} CPU s on abandoned meshes"
    );
    let (status, _) = st.call("GET", "/api/model", None);
    assert_eq!(status, 200);
}

/// Issue 38, item 11: each shipped checkpoint's manifest records the recipe that
/// makes its dataset (they named counts and machines that did not), and a shape
/// regenerated from it is the shipped one: the same parameters and sample counts (the
/// counts depend on every sample's side of the surface), and where the manifest has
/// checksums, the same file.
#[test]
fn the_shipped_datasets_are_regenerated_by_their_recorded_recipes() {
    let d = tmp("hostile4-recipes");
    for (checkpoint, shape) in [("tables", "table_0007"), ("glyphs", "glyph_0100")] {
        let shipped = Manifest::load(&repo().join("checkpoints").join(checkpoint)).unwrap();
        let entry = shipped.find(shape).unwrap();
        let (family, index) = shape.rsplit_once('_').unwrap();
        let index: usize = index.parse().unwrap();
        // The last command of the recipe that makes this family's shape `index`.
        let command = shipped
            .recipe()
            .filter_map(|c| {
                let words: Vec<&str> = c.split_whitespace().collect();
                let at = words.iter().position(|w| *w == "--count")?;
                let count: usize = words.get(at + 1)?.parse().ok()?;
                (words[..3] == ["idrag", "gen", family] && index < count).then_some((words, count))
            })
            .last();
        let (words, count) =
            command.unwrap_or_else(|| panic!("{checkpoint}: no command makes {shape}"));
        assert!(!words.contains(&"--out"), "{words:?}");
        let out = d.join(checkpoint);
        let mut args: Vec<String> = words[1..].iter().map(|w| w.to_string()).collect();
        args.extend([
            "--shard".into(),
            format!("{index}/{count}"),
            "--out".into(),
            s(&out).into(),
        ]);
        ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
        let made = Manifest::load(&out).unwrap();
        let again = made.find(shape).unwrap();
        assert_eq!(again.params, entry.params, "{shape}");
        assert_eq!((again.pos, again.neg), (entry.pos, entry.neg), "{shape}");
        if let Some(crc) = entry.crc32 {
            assert_eq!(again.crc32, Some(crc), "{shape}: another file");
        }
        assert_eq!(
            (made.dim, made.samples_per_shape, made.seed),
            (shipped.dim, shipped.samples_per_shape, shipped.seed)
        );
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// Issue 38, item 8: on the shipped tables, a drag of the top 3 units up (or 1e6)
/// claimed success with the latent moved by 2.6; targets outside the decoder's
/// domain are refused, and an edit inside it that carries the latent far from the
/// training codes says so (a short one does not).
#[test]
fn decoder_drags_outside_the_domain_are_refused_and_far_latents_noted() {
    let d = tmp("hostile4-domain");
    std::fs::create_dir_all(&d).unwrap();
    let model = ["--model", "checkpoints/tables", "--shape", "3"];
    let drag = |name: &str, up: f64| {
        write(
            &d,
            name,
            &format!(
                r#"{{"constraints": [{{"kind": "drag", "source": [0.0, 0.32, 0.0], "target": [0.0, {}, 0.0], "terms": {{"curvature": 0.01}}}}]}}"#,
                0.32 + up
            ),
        )
    };
    for (name, up) in [("far.json", 3.0), ("farther.json", 1e6)] {
        let spec = drag(name, up);
        let out = d.join(name).with_extension("out");
        let err = fails(&edit_args(&model, &spec, s(&out)));
        assert!(
            err.contains("constraints[0].target") && err.contains("outside the model's domain"),
            "{err}"
        );
        assert!(!out.exists());
    }
    let notes = |name: &str, up: f64| {
        let spec = drag(name, up);
        let out = d.join(name).with_extension("out");
        ok(&edit_args(&model, &spec, s(&out)));
        let report = json(&std::fs::read_to_string(out.join("report.json")).unwrap());
        report["notes"].to_string()
    };
    let long = notes("long.json", 0.4);
    assert!(
        long.contains("spreads from the training codes' mean"),
        "{long}"
    );
    let short = notes("short.json", 0.05);
    assert!(!short.contains("training codes"), "{short}");
    let _ = std::fs::remove_dir_all(&d);
}

/// Issue 38, item 3: 64 streams of a finished drag each end after its last event
/// (they stayed open and kept the studio from answering), and streams of a running
/// drag are bounded with a 429 while the studio goes on answering.
#[test]
fn live_streams_end_with_their_drag_and_are_bounded() {
    let st = Studio::start(&["--model", "circle", "--param", "radius=0.3"]);
    let id = st.json("POST", "/api/sessions", None)["session"]
        .as_str()
        .unwrap()
        .to_string();
    let start = r#"{"spec": {"constraints": [{"kind": "drag", "source": [0.3, 0.0], "target": [0.3, 0.0]}]}}"#;
    let url = |p: &str| format!("/api/sessions/{id}/{p}");
    st.json("POST", &url("live"), Some(start));
    let target = st.call(
        "POST",
        &url("live/target"),
        Some(r#"{"target": [0.32, 0.0]}"#),
    );
    assert!(target.0 < 300, "{target:?}");
    let release = st.call(
        "POST",
        &url("live/release"),
        Some(r#"{"target": [0.32, 0.0]}"#),
    );
    assert!(release.0 < 300, "{release:?}");
    let t = std::time::Instant::now();
    while st.json("GET", &url("job"), None)["state"] == "running" {
        assert!(t.elapsed().as_secs() < 30, "the release did not finish");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let stream = format!(
        "GET {} HTTP/1.1\r\nHost: {}\r\nConnection: close\r\n\r\n",
        url("live/stream"),
        st.addr
    );
    let t = std::time::Instant::now();
    let late: Vec<(u16, String)> = std::thread::scope(|sc| {
        let handles: Vec<_> = (0..64)
            .map(|_| sc.spawn(|| raw_http(&st.addr, stream.as_bytes())))
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    assert!(t.elapsed().as_secs() < 20, "{:?}", t.elapsed());
    for (status, body) in &late {
        assert_eq!(*status, 200, "{body}");
        assert!(body.contains("\"final\":true"), "{body}");
    }
    assert_eq!(st.call("GET", "/api/model", None).0, 200);

    // A running drag: its streams held open, the fifth refused by name.
    st.json("POST", &url("live"), Some(start));
    let held: Vec<(u16, std::net::TcpStream)> = (0..6)
        .map(|_| {
            use std::io::{Read, Write};
            let mut s = std::net::TcpStream::connect(&st.addr).unwrap();
            s.write_all(stream.as_bytes()).unwrap();
            s.set_read_timeout(Some(std::time::Duration::from_secs(10)))
                .unwrap();
            let mut head = [0u8; 12];
            s.read_exact(&mut head).unwrap();
            let status = String::from_utf8_lossy(&head[9..12]).parse().unwrap();
            (status, s)
        })
        .collect();
    let statuses: Vec<u16> = held.iter().map(|(c, _)| *c).collect();
    let per_session = idrag_limits::STUDIO_STREAMS_PER_SESSION.max as usize;
    assert_eq!(
        statuses,
        [vec![200; per_session], vec![429; 6 - per_session]].concat()
    );
    assert_eq!(st.call("GET", "/api/model", None).0, 200);
    assert_eq!(st.call("DELETE", &url("job"), None).0, 200);
}

#[test]
fn a_mesh_at_the_largest_resolution_stays_under_the_memory_ceiling() {
    let d = tmp("hostile2-memory");
    let model = model_of(
        &d,
        "small",
        3,
        serde_json::json!({"op": "sphere", "radius": 0.1}),
    );
    let res = idrag_limits::GRID_RESOLUTION.max.to_string();
    let mut child = Command::new(env!("CARGO_BIN_EXE_idrag"))
        .args([
            "mesh",
            "--model",
            &model,
            "--resolution",
            &res,
            "--out",
            s(&d.join("m.obj")),
        ])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // The child's peak resident size (VmHWM), read until it exits.
    let mut peak_kb = 0u64;
    let status = loop {
        if let Ok(text) = std::fs::read_to_string(format!("/proc/{}/status", child.id())) {
            let hwm = text
                .lines()
                .find_map(|l| l.strip_prefix("VmHWM:"))
                .and_then(|v| v.trim().trim_end_matches(" kB").trim().parse().ok());
            peak_kb = peak_kb.max(hwm.unwrap_or(0));
        }
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    };
    assert!(status.success());
    // The documented ceiling (docs/limits.md, limits table): about 1.5 GB.
    assert!(peak_kb < 1_600_000, "peak {peak_kb} kB");
    let (m, _) = Mesh::load_obj(&d.join("m.obj")).unwrap();
    assert_eq!(m.components(), 1);
    let _ = std::fs::remove_dir_all(&d);
}
