//! Hostile input (issue 19): every reproducer of the issue as a regression test, the
//! files that must never be clobbered, corrupt checkpoints and datasets, and a bounded
//! load test of the studio.

use super::*;

/// Runs `idrag`, expects a clean refusal: exit status 1 or 2 (an error, not a signal
/// or an abort), no panic, and `says` in the message. Returns stderr.
fn refused(args: &[&str], says: &str) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_idrag"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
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
        refused(
            &[
                "train",
                "--data",
                s(&data),
                "--out",
                s(&d.join("run")),
                "--config",
                &c,
            ],
            says,
        );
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
    let o2 = ok(&[
        "train",
        "--data",
        s(&data),
        "--out",
        s(&d.join("nodim")),
        "--config",
        &c,
    ]);
    assert!(o2.contains("trained 1 epochs"), "{o2}");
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
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("kept the best iterate"), "{err}");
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
    ok(&[
        "train",
        "--data",
        s(&data),
        "--out",
        s(&run_dir),
        "--config",
        &cfg,
    ]);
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
        refused(
            &[
                "train",
                "--data",
                s(&data),
                "--out",
                s(&d.join("run2")),
                "--config",
                &cfg,
            ],
            says,
        );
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
    let err = refused(
        &[
            "train",
            "--data",
            s(&data),
            "--out",
            s(&d.join("run3")),
            "--config",
            &cfg,
        ],
        "corrupt",
    );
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
    let readme =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap();
    for l in idrag_limits::ALL {
        let row = format!("| {} | {}..={} |", l.what, l.min, l.max);
        assert!(readme.contains(&row), "README lacks `{row}`");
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
    ok(&[
        "train",
        "--data",
        s(&data),
        "--out",
        s(&run_dir),
        "--config",
        &cfg,
    ]);
    let v = json(&ok(&[
        "eval",
        "--checkpoint",
        s(&run_dir),
        "--resolution",
        "64",
        "--json",
    ]));
    let iou = v["train_mean"].as_f64().unwrap();
    // A small decoder after 30 epochs: a rough disc, but a number that means something.
    assert!(iou > 0.5 && iou <= 1.0, "{v}");
    let _ = std::fs::remove_dir_all(&d);
}
