//! Issue 28: burn's devices as an option, training split across devices, and work
//! split into a job array's parts (`--shard I/N` on `gen`, `reconstruct --data` and `eval`; `gen merge`).

use super::*;

/// A tiny circle dataset and a small 2D config, for the device tests.
fn circle_data(out: &Path) -> (PathBuf, PathBuf) {
    let data = out.join("data");
    ok(&[
        "gen",
        "model",
        "--model",
        "circle",
        "--count",
        "4",
        "--seed",
        "5",
        "--samples",
        "3000",
        "--out",
        s(&data),
    ]);
    let cfg = out.join("config.json");
    std::fs::write(
        &cfg,
        r#"{"decoder": {"dim": 2, "latent": 8, "hidden": 32, "layers": 2}, "epochs": 4, "shapes_per_batch": 4,
            "samples_per_shape": 256, "lr_weights": 0.002, "lr_latents": 0.002, "checkpoint_every": 2, "engine": "burn"}"#,
    )
    .unwrap();
    (data, cfg)
}

fn train_on(data: &Path, cfg: &Path, run: &Path, device: &[&str]) -> Vec<f64> {
    let mut args = vec![
        "train",
        "--data",
        s(data),
        "--out",
        s(run),
        "--config",
        s(cfg),
    ];
    args.extend_from_slice(device);
    ok(&args);
    std::fs::read_to_string(run.join("train_log.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect()
}

fn assert_same_curve(a: &[f64], b: &[f64], tolerance: f64, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}");
    for (x, y) in a.iter().zip(b) {
        assert!(
            (x - y).abs() <= tolerance * y.abs(),
            "{what}: loss {x} against {y} (curves {a:?} and {b:?})"
        );
    }
}

/// `idrag devices` names what this build has; a device it lacks, or a malformed
/// name, is a clear error; two devices train as one; the fused engine says it stays on
/// the CPU.
#[test]
fn devices_are_listed_chosen_and_split_a_batch() {
    let listed = json(&ok(&["devices", "--json"]));
    let built: Vec<&str> = listed["built"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert!(built.contains(&"flex"), "{listed}");
    let text = ok(&["devices"]);
    assert!(text.contains("backends in this build: flex"), "{text}");
    for (name, feature) in listed["not_built"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| (v[0].as_str().unwrap(), v[1].as_str().unwrap()))
    {
        let err = fails(&[
            "reconstruct",
            "--checkpoint",
            "checkpoints/glyphs",
            "--samples",
            "x.npz",
            "--out",
            "x",
            "--solver",
            "adam",
            "--device",
            name,
        ]);
        assert!(err.contains(&format!("--features {feature}")), "{err}");
    }
    let err = fails(&["train", "--data", "x", "--out", "y", "--device", "tpu:0"]);
    assert!(err.contains("`tpu:0` is not one of"), "{err}");
    // Issue 38, item 11: a signed adapter number, a device no fit uses, and a part
    // of one shape are refused, not read as something else or ignored.
    let err = fails(&["train", "--data", "x", "--out", "y", "--device", "wgpu:+1"]);
    assert!(err.contains("`+1` is not an adapter number"), "{err}");
    let ck = ["--checkpoint", "checkpoints/glyphs"];
    let err = fails(&[&["eval", "--shapes", "1", "--device", "cuda:0"], &ck[..]].concat());
    assert!(
        err.contains("--device `cuda:0` would not be used: nothing is fitted"),
        "{err}"
    );
    let one = ["reconstruct", "--samples", "x.npz", "--out", "x"];
    let err = fails(&[&one[..], &ck, &["--device", "wgpu"]].concat());
    assert!(
        err.contains("Levenberg–Marquardt fits on the CPU kernel"),
        "{err}"
    );
    let err = fails(&[&one[..], &ck, &["--shard", "1/3"]].concat());
    assert!(
        err.contains("--shard 1/3 splits the shapes of a dataset"),
        "{err}"
    );

    let out = tmp("devices");
    let (data, cfg) = circle_data(&out);
    let one = train_on(&data, &cfg, &out.join("one"), &[]);
    let two = train_on(&data, &cfg, &out.join("two"), &["--devices", "flex,flex"]);
    assert_same_curve(&two, &one, 1e-5, "two flex devices against one");
    let err = fails(&[
        "train",
        "--data",
        s(&data),
        "--out",
        s(&out.join("f")),
        "--config",
        s(&cfg),
        "--devices",
        "flex,flex",
        "--engine",
        "fused",
    ]);
    assert!(err.contains("fused computes on this CPU alone"), "{err}");
    let _ = std::fs::remove_dir_all(&out);
}

/// With the `wgpu` feature (CI builds it, with lavapipe installed): a decoder trains
/// on wgpu as on flex, and split across wgpu and flex as on one device. Without the
/// feature or an adapter the test says so and passes, unless IDRAG_REQUIRE_GPU (set
/// by `.ci/run`) asks for it.
#[test]
fn a_decoder_trains_on_wgpu_as_on_flex() {
    let listed = json(&ok(&["devices", "--json"]));
    let has = |name: &str| {
        listed["built"]
            .as_array()
            .unwrap()
            .iter()
            .any(|v| v == name)
    };
    if !has("wgpu") {
        assert!(
            std::env::var_os("IDRAG_REQUIRE_GPU").is_none(),
            "IDRAG_REQUIRE_GPU is set, but this idrag was built without the `wgpu` feature"
        );
        eprintln!("skipped: this idrag was built without the `wgpu` feature");
        return;
    }
    let adapters = listed["adapters"].as_array().unwrap();
    if adapters.is_empty() {
        assert!(
            std::env::var_os("IDRAG_REQUIRE_GPU").is_none(),
            "IDRAG_REQUIRE_GPU is set, but wgpu finds no adapter (install mesa-vulkan-drivers): {listed}"
        );
        eprintln!("skipped: wgpu finds no adapter here ({})", listed["notes"]);
        return;
    }
    eprintln!("adapters: {adapters:?}");
    // Outside a Wayland session the survey says nothing about a display it has no use
    // for (Mesa's driver printed an XDG_RUNTIME_DIR error at each survey).
    let o = Command::new(env!("CARGO_BIN_EXE_idrag"))
        .arg("devices")
        .env_remove("XDG_RUNTIME_DIR")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success() && !err.contains("XDG_RUNTIME_DIR"),
        "{err}"
    );
    let out = tmp("wgpu");
    let (data, cfg) = circle_data(&out);
    let flex = train_on(&data, &cfg, &out.join("flex"), &[]);
    let gpu = train_on(&data, &cfg, &out.join("gpu"), &["--device", "wgpu"]);
    assert_same_curve(&gpu, &flex, 1e-3, "wgpu against flex");
    let both = train_on(&data, &cfg, &out.join("both"), &["--devices", "wgpu,flex"]);
    assert_same_curve(&both, &flex, 1e-3, "wgpu and flex together against flex");
    // A run trained on two devices resumes on one.
    let mut resumed = vec!["train", "--data", s(&data), "--out"];
    let both_dir = out.join("both");
    resumed.extend_from_slice(&[
        s(&both_dir),
        "--epochs",
        "6",
        "--resume",
        "--device",
        "flex",
    ]);
    ok(&resumed);
    let err = fails(&[
        "train",
        "--data",
        s(&data),
        "--out",
        s(&out.join("n")),
        "--device",
        "wgpu:9",
    ]);
    assert!(err.contains("no adapter 9"), "{err}");
    let _ = std::fs::remove_dir_all(&out);
}

/// Issue 38, items 5–7: an empty part is a part that merges; a rerun into another
/// family's dataset is refused by name; `gen merge` checks every file's content (not
/// only a recorded checksum) and a refusal leaves the target as it was.
#[test]
fn gen_parts_always_merge_and_a_merge_checks_every_file() {
    let out = tmp("shards-hostile");
    let gen_args = |family: &str, count: &str, shard: &str, dir: &Path| {
        vec![
            "gen".to_string(),
            family.into(),
            "--count".into(),
            count.into(),
            "--samples".into(),
            "1000".into(),
            "--resolution".into(),
            "32".into(),
            "--shard".into(),
            shard.into(),
            "--out".into(),
            s(dir).into(),
        ]
    };
    let run = |args: Vec<String>| ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let refused = |args: Vec<String>| fails(&args.iter().map(String::as_str).collect::<Vec<_>>());
    // Item 5: 2 shapes in 3 parts; the last part is empty, and mergeable.
    let q: Vec<PathBuf> = (0..3).map(|i| out.join(format!("q{i}"))).collect();
    for (i, dir) in q.iter().enumerate() {
        run(gen_args("glyph", "2", &format!("{i}/3"), dir));
    }
    assert!(Manifest::load(&q[2]).unwrap().shapes.is_empty());
    let merge = |parts: &[&PathBuf], to: &Path| {
        let mut args = vec!["gen".to_string(), "merge".into()];
        args.extend(parts.iter().map(|p| s(p).to_string()));
        args.extend(["--out".into(), s(to).into()]);
        args
    };
    run(merge(&[&q[0], &q[1], &q[2]], &out.join("q")));
    assert_eq!(Manifest::load(&out.join("q")).unwrap().shapes.len(), 2);

    // Item 6: a vase run into a table dataset.
    let mix = out.join("mix");
    run(gen_args("table", "1", "0/1", &mix));
    let err = refused(gen_args("vase", "1", "0/1", &mix));
    assert!(err.contains("shapes of `table`, not `vase`"), "{err}");
    assert_eq!(Manifest::load(&mix).unwrap().shapes.len(), 1);
    // Asked for, the vase is added, and the manifest's recipe says by what.
    run([gen_args("vase", "1", "0/1", &mix), vec!["--add".into()]].concat());
    let m = Manifest::load(&mix).unwrap();
    assert_eq!(m.shapes.len(), 2);
    assert!(m.command.starts_with("idrag gen table"), "{}", m.command);
    assert_eq!(m.added_by.len(), 1);
    assert!(m.added_by[0].starts_with("idrag gen vase") && m.added_by[0].ends_with("--add"));
    assert!(!m.added_by[0].contains("--out"), "{:?}", m.added_by);

    // Item 7: parts whose checksums were removed from their manifests.
    let p: Vec<PathBuf> = (0..2).map(|i| out.join(format!("p{i}"))).collect();
    for (i, dir) in p.iter().enumerate() {
        run(gen_args("glyph", "4", &format!("{i}/2"), dir));
    }
    let edit_manifest = |dir: &Path, f: &dyn Fn(&mut serde_json::Value)| {
        let path = dir.join("manifest.json");
        let mut m = json(&std::fs::read_to_string(&path).unwrap());
        for e in m["shapes"].as_array_mut().unwrap() {
            e.as_object_mut().unwrap().remove("crc32");
        }
        f(&mut m);
        std::fs::write(&path, m.to_string()).unwrap();
    };
    let first_file = Manifest::load(&p[1]).unwrap().shapes[0].file.clone();
    let sample_file = p[1].join(&first_file);
    let original = std::fs::read(&sample_file).unwrap();
    // The sample file altered: an outside sample moved inside.
    let mut arrays = idrag_dataset::read_npz(&sample_file).unwrap();
    let pos = arrays.get_mut("pos").unwrap();
    let w = pos.shape[1];
    pos.data[w - 1] = -0.25;
    let neg = arrays["neg"].clone();
    idrag_dataset::write_npz(&sample_file, &[("pos", &arrays["pos"]), ("neg", &neg)]).unwrap();
    edit_manifest(&p[1], &|_| {});
    let target = out.join("p");
    let err = refused(merge(&[&p[0], &p[1]], &target));
    assert!(
        err.contains(&first_file) && err.contains("row 0 of `pos`"),
        "{err}"
    );
    assert!(!target.exists(), "a refused merge made its target");
    // The file as made, but the manifest's count of outside samples off by one.
    std::fs::write(&sample_file, &original).unwrap();
    edit_manifest(&p[1], &|m| {
        let e = &mut m["shapes"][0];
        e["pos"] = (e["pos"].as_u64().unwrap() - 1).into();
    });
    let err = refused(merge(&[&p[0], &p[1]], &target));
    assert!(err.contains("the manifest lists"), "{err}");
    edit_manifest(&p[1], &|m| {
        let e = &mut m["shapes"][0];
        e["pos"] = (e["pos"].as_u64().unwrap() + 1).into();
    });
    // A clash with another file in the target: refused before anything is copied.
    let last = Manifest::load(&p[1]).unwrap().shapes[1].file.clone();
    std::fs::create_dir_all(&target).unwrap();
    std::fs::write(target.join(&last), b"someone else's").unwrap();
    let err = refused(merge(&[&p[0], &p[1]], &target));
    assert!(err.contains("is not the part's file"), "{err}");
    let left: Vec<_> = std::fs::read_dir(&target).unwrap().collect();
    assert_eq!(left.len(), 1, "the refused merge wrote into its target");
    std::fs::remove_file(target.join(&last)).unwrap();
    // A shape listed in both parts: named as a copied manifest, not as a part to
    // finish.
    let shapes_of = |dir: &Path| json(&std::fs::read_to_string(dir.join("manifest.json")).unwrap());
    let saved = std::fs::read_to_string(p[1].join("manifest.json")).unwrap();
    let mut copied = shapes_of(&p[1]);
    let borrowed = shapes_of(&p[0])["shapes"][0].clone();
    copied["shapes"]
        .as_array_mut()
        .unwrap()
        .push(borrowed.clone());
    std::fs::write(p[1].join("manifest.json"), copied.to_string()).unwrap();
    let err = refused(merge(&[&p[0], &p[1]], &target));
    assert!(
        err.contains(&format!(
            "the shape `{}` is listed in",
            borrowed["name"].as_str().unwrap()
        )) && !err.contains("rerun its gen command"),
        "{err}"
    );
    std::fs::write(p[1].join("manifest.json"), &saved).unwrap();
    // Checked by content, the parts merge, the merge says that p1 had no checksums,
    // and the merged manifest records every checksum.
    let args = merge(&[&p[0], &p[1]], &target);
    let o = super::run(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains(&format!(
            "`{}` lists no checksum for 2 of its 2 shapes",
            s(&p[1])
        )) && !err.contains(s(&p[0])),
        "{err}"
    );
    let merged = Manifest::load(&target).unwrap();
    assert_eq!(merged.shapes.len(), 4);
    for e in &merged.shapes {
        assert_eq!(
            e.crc32,
            Some(idrag_files::file_checksum(&target.join(&e.file)).unwrap())
        );
    }
    // Samples scaled a millionfold (checksums recomputed, so only the content can
    // tell): refused by merge and by train, naming the row; a shape without outside
    // samples likewise; a gen rerun remakes such a file instead of keeping it.
    let q0 = Manifest::load(&q[0]).unwrap();
    let scaled_file = q[0].join(&q0.shapes[0].file);
    let made = std::fs::read(&scaled_file).unwrap();
    let mut arrays = idrag_dataset::read_npz(&scaled_file).unwrap();
    for a in arrays.values_mut() {
        a.data.iter_mut().for_each(|v| *v *= 1e6);
    }
    let reseal = |arrays: &std::collections::BTreeMap<String, idrag_dataset::Array>| {
        let sum = idrag_dataset::write_npz(
            &scaled_file,
            &[("pos", &arrays["pos"]), ("neg", &arrays["neg"])],
        )
        .unwrap();
        let mut m = shapes_of(&q[0]);
        m["shapes"][0]["crc32"] = sum.into();
        m["shapes"][0]["pos"] = arrays["pos"].shape[0].into();
        std::fs::write(q[0].join("manifest.json"), m.to_string()).unwrap();
    };
    reseal(&arrays);
    let err = refused(merge(&[&q[0], &q[1], &q[2]], &out.join("q-scaled")));
    assert!(
        err.contains("row 0 of `pos` lies at") && err.contains("outside the box"),
        "{err}"
    );
    let config = out.join("cfg.json");
    std::fs::write(
        &config,
        r#"{"epochs": 1, "decoder": {"hidden": 8, "layers": 1}}"#,
    )
    .unwrap();
    let train = |data: &Path| {
        vec![
            "train".to_string(),
            "--data".into(),
            s(data).into(),
            "--out".into(),
            s(&out.join("run")).into(),
            "--config".into(),
            s(&config).into(),
        ]
    };
    let err = refused(train(&q[0]));
    assert!(err.contains("outside the box"), "{err}");
    let mut arrays = idrag_dataset::read_npz(&scaled_file).unwrap();
    arrays.insert("pos".into(), idrag_dataset::Array::new(vec![0, 3], vec![]));
    arrays
        .values_mut()
        .for_each(|a| a.data.iter_mut().for_each(|v| *v /= 1e6));
    reseal(&arrays);
    let err = refused(merge(&[&q[0], &q[1], &q[2]], &out.join("q-empty")));
    assert!(
        err.contains("`pos` holds no sample outside the surface"),
        "{err}"
    );
    run(gen_args("glyph", "2", "0/3", &q[0]));
    assert_eq!(
        std::fs::read(&scaled_file).unwrap(),
        made,
        "the rerun remade the file gen makes"
    );
    run(merge(&[&q[0], &q[1], &q[2]], &out.join("q-again")));
    let _ = std::fs::remove_dir_all(&out);
}

/// A dataset made in parts and merged is, file for file and byte for byte, the
/// dataset one run writes; `eval --shard` scores disjoint parts of the shapes.
#[test]
fn gen_shards_merge_into_the_dataset_one_run_writes() {
    let out = tmp("shards");
    let make = |dir: &Path, shard: &str| {
        ok(&[
            "gen",
            "glyph",
            "--count",
            "5",
            "--seed",
            "4",
            "--samples",
            "2000",
            "--shard",
            shard,
            "--out",
            s(dir),
        ])
    };
    make(&out.join("whole"), "0/1");
    let parts: Vec<PathBuf> = (0..3).map(|i| out.join(format!("part{i}"))).collect();
    for (i, p) in parts.iter().enumerate() {
        make(p, &format!("{i}/3"));
    }
    assert_eq!(Manifest::load(&parts[0]).unwrap().shapes.len(), 2);
    // A part missing, or a whole dataset given as a part, is refused before writing.
    let err = fails(&[
        "gen",
        "merge",
        s(&parts[0]),
        s(&parts[2]),
        "--out",
        s(&out.join("m1")),
    ]);
    assert!(err.contains("part 1/3 is missing"), "{err}");
    let err = fails(&[
        "gen",
        "merge",
        s(&out.join("whole")),
        "--out",
        s(&out.join("m1")),
    ]);
    assert!(
        err.contains("not a part (one made with a `shard` setting)"),
        "{err}"
    );
    assert!(!out.join("m1").join("manifest.json").exists());
    // A part's directory resumes only as that part.
    let err = fails(&[
        "gen",
        "glyph",
        "--count",
        "5",
        "--seed",
        "4",
        "--samples",
        "2000",
        "--shard",
        "0/2",
        "--out",
        s(&parts[0]),
    ]);
    assert!(err.contains("part 0/3"), "{err}");
    let merged = out.join("merged");
    let mut args = vec!["gen", "merge"];
    args.extend(parts.iter().map(|p| s(p)));
    args.extend_from_slice(&["--out", s(&merged)]);
    ok(&args);
    let files = |d: &Path| {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    assert_eq!(files(&merged), files(&out.join("whole")));
    assert_eq!(files(&merged).len(), 6);
    for f in files(&merged) {
        assert_eq!(
            std::fs::read(merged.join(&f)).unwrap(),
            std::fs::read(out.join("whole").join(&f)).unwrap(),
            "{f}"
        );
    }
    // Merging again into the merged dataset is refused; nothing is replaced.
    let err = fails(&args);
    assert!(err.contains("already holds a dataset"), "{err}");

    // reconstruct --data fits one part of a dataset's shapes, each into its own directory.
    let rec = out.join("rec");
    ok(&[
        "reconstruct",
        "--checkpoint",
        "checkpoints/glyphs",
        "--data",
        s(&out.join("whole")),
        "--shard",
        "1/3",
        "--out",
        s(&rec),
        "--iterations",
        "5",
    ]);
    assert_eq!(files(&rec), ["glyph_0002", "glyph_0003"]);
    assert!(rec.join("glyph_0003/latent.json").is_file());

    // eval's parts are disjoint and together score what one run scores.
    let eval = |shard: &str| {
        json(&ok(&[
            "eval",
            "--checkpoint",
            "checkpoints/glyphs",
            "--shapes",
            "5",
            "--resolution",
            "32",
            "--shard",
            shard,
            "--json",
        ]))
    };
    let names = |v: &serde_json::Value| -> Vec<(String, f64)> {
        v["shapes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| {
                (
                    r["name"].as_str().unwrap().to_string(),
                    r["iou"].as_f64().unwrap(),
                )
            })
            .collect()
    };
    let whole = names(&eval("0/1"));
    let mut joined = names(&eval("0/2"));
    joined.extend(names(&eval("1/2")));
    assert_eq!(whole.len(), 5);
    assert_eq!(joined, whole);
    let _ = std::fs::remove_dir_all(&out);
}
