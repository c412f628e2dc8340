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
    assert!(err.contains("not a part made with --shard"), "{err}");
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
