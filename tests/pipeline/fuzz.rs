//! Property-based fuzzing (issue 19) of every reader of user input: model files and
//! their expressions, edit files, OBJ meshes, `.npz` samples, manifests, checkpoints
//! and the studio's request handlers. Inputs are grammar-built or mutated from real
//! files; each target must answer with a value or an error, never a panic (proptest
//! fails a case that panics and shrinks it). Case counts are fixed so CI stays fast;
//! `PROPTEST_CASES` raises them all for a longer local run.

use super::*;
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};

/// The configuration of a target: `cases` unless `PROPTEST_CASES` says otherwise,
/// a fixed seed so that a CI failure reproduces.
fn runner(cases: u32) -> TestRunner {
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(cases);
    eprintln!("fuzz: {cases} cases");
    TestRunner::new_with_rng(
        Config {
            cases,
            failure_persistence: None,
            ..Config::default()
        },
        proptest::test_runner::TestRng::deterministic_rng(
            proptest::test_runner::RngAlgorithm::ChaCha,
        ),
    )
}

/// A few random edits of `base`'s bytes: replace, insert, delete, truncate.
fn mutated(base: Vec<u8>) -> impl Strategy<Value = Vec<u8>> {
    let n = base.len().max(1);
    prop::collection::vec((0..4u8, 0..n, any::<u8>()), 1..6).prop_map(move |edits| {
        let mut b = base.clone();
        for (kind, at, byte) in edits {
            let at = at.min(b.len());
            match kind {
                0 if at < b.len() => b[at] = byte,
                1 => b.insert(at, byte),
                2 if at < b.len() => {
                    b.remove(at);
                }
                _ => b.truncate(at),
            }
        }
        b
    })
}

/// Text mutations that keep JSON-ish tokens in play: a mutated file, or one with a
/// number replaced by an extreme one.
fn mutated_json(base: &str) -> impl Strategy<Value = String> {
    let numbers = prop::sample::select(vec![
        "1e308",
        "-1e308",
        "0",
        "-0",
        "1e-320",
        "NaN",
        "\"x\"",
        "[]",
        "{}",
        "null",
        "4294967296",
        "-1",
        "1e9",
        "18446744073709551616",
    ]);
    let text = base.to_string();
    let digits: Vec<usize> = text
        .char_indices()
        .filter(|(_, c)| c.is_ascii_digit())
        .map(|(i, _)| i)
        .collect();
    prop_oneof![
        mutated(base.as_bytes().to_vec()).prop_map(|b| String::from_utf8_lossy(&b).to_string()),
        (prop::sample::select(digits), numbers).prop_map(move |(at, n)| {
            let end = text[at..]
                .find(|c: char| !(c.is_ascii_digit() || c == '.' || c == 'e' || c == '-'))
                .map_or(text.len(), |k| at + k);
            format!("{}{n}{}", &text[..at], &text[end..])
        }),
    ]
}

/// Expressions from the grammar's tokens, balanced or not.
fn expression() -> impl Strategy<Value = String> {
    let tokens = prop::sample::select(vec![
        "r", "h", "+", "-", "*", "/", "(", ")", "sin(", "cos(", "sqrt(", "abs(", "exp(", "ln(",
        "min(", "max(", ",", "pi", "2", "0", "1e308", "1e-300", ".5", "3e", " ", "foo(",
    ]);
    prop::collection::vec(tokens, 1..80).prop_map(|t| t.concat())
}

#[test]
fn fuzz_model_files_and_expressions() {
    let mut r = runner(400);
    r.run(&(expression(), -2.0f64..2.0, -2.0f64..2.0), |(e, x, y)| {
        let file = serde_json::json!({"name": "f", "dim": 3,
            "params": [{"name": "r", "default": 0.5, "min": 0.1, "max": 1.0},
                       {"name": "h", "default": 0.2, "min": 0.0, "max": 1.0}],
            "shape": {"op": "translate", "by": [0, e.clone(), 0],
                      "child": {"op": "sphere", "radius": e}}});
        if let Ok(m) = idrag_shape::Model::from_json(&file.to_string()) {
            // A model that loads evaluates to finite values at its defaults.
            let v = m.eval_f64(&m.defaults(), &[x * 0.1, y * 0.1, 0.0]);
            prop_assert!(v.is_finite(), "{v}");
            let f = idrag_field::ProceduralField::new(m.clone(), m.defaults());
            let _ = idrag_field::probe(&f, &m.defaults(), &[vec![x, y, 0.3]]);
        }
        Ok(())
    })
    .unwrap();
    let base = std::fs::read_to_string(repo().join("examples/models/snowball.json")).unwrap();
    let mut r = runner(400);
    r.run(&mutated_json(&base), |text| {
        if let Ok(m) = idrag_shape::Model::from_json(&text) {
            let _ = m.eval_f64(&m.defaults(), &[0.1, 0.2, 0.3]);
        }
        Ok(())
    })
    .unwrap();
}

#[test]
fn fuzz_edit_files() {
    let model = idrag_shape::families::builtin("circle").unwrap();
    let field = idrag_field::ProceduralField::new(model.clone(), model.defaults());
    let root = repo();
    let bases = [
        "examples/edits/circle-grow.json",
        "examples/edits/ellipse-tip.json",
        "examples/figures/fig8-rounded-corner-steps.json",
    ]
    .map(|p| std::fs::read_to_string(root.join(p)).unwrap());
    for base in bases {
        let mut r = runner(200);
        r.run(&mutated_json(&base), |text| {
            if let Ok(mut spec) = idrag_drag::EditSpec::from_json(&text)
                && idrag_drag::check(&field, &spec).is_ok()
            {
                // What passes the check runs (briefly) without a panic.
                spec.solver.iterations = Some(spec.solver.iterations().min(20));
                spec.solver.steps = spec.solver.steps.min(2);
                // (A mutated target far away would take hundreds of increments.)
                spec.solver.continuation_length = spec.solver.continuation_length.max(0.1);
                // What it returns keeps the invariants of a report: one entry per
                // constraint, finite energies and residuals, θ inside the model's
                // ranges; a refusal names what it refuses.
                match idrag_drag::solve(&field, &spec, idrag_drag::SolveOptions::default()) {
                    Ok(r) => {
                        let report = &r.report;
                        assert_eq!(report.constraints.len(), spec.constraints.len(), "{text}");
                        assert!(
                            report.energy_before.is_finite() && report.energy_after.is_finite(),
                            "{text}"
                        );
                        assert!(
                            report
                                .constraints
                                .iter()
                                .all(|c| c.residual.is_finite() && c.residual >= 0.0),
                            "{text}"
                        );
                        let bounds = model.params.iter().map(|p| (p.min, p.max));
                        assert!(
                            r.theta
                                .iter()
                                .zip(bounds)
                                .all(|(t, (lo, hi))| (lo..=hi).contains(t)),
                            "{text}: θ {:?}",
                            r.theta
                        );
                    }
                    Err(e) => assert!(!e.to_string().is_empty(), "{text}"),
                }
            }
            Ok(())
        })
        .unwrap();
    }
}

#[test]
fn fuzz_obj_meshes() {
    let d = tmp("fuzz-obj");
    std::fs::create_dir_all(&d).unwrap();
    let word = prop::sample::select(vec![
        "v", "f", "vt", "vn", "o", "g", "#", "1", "2", "3", "-1", "0", "4", "0.5", "nan", "inf",
        "1e30", "-1e38", "1/2/3", "2//1", "\n", "\n", "\n", " ",
    ]);
    let lines = prop::collection::vec(word, 0..120).prop_map(|w| w.join(" "));
    let spot = std::fs::read(meshes().join("spot.obj")).unwrap();
    let mut r = runner(300);
    let p = d.join("m.obj");
    r.run(
        &prop_oneof![
            lines.prop_map(String::into_bytes),
            mutated(spot[..4000.min(spot.len())].to_vec()),
        ],
        |bytes| {
            std::fs::write(&p, &bytes).unwrap();
            if let Ok((m, _)) = Mesh::load_obj(&p) {
                let n = m.vertices.len() as u32;
                prop_assert!(m.faces.iter().flatten().all(|&i| i < n));
                prop_assert!(m.vertices.iter().flatten().all(|c| c.is_finite()));
            }
            Ok(())
        },
    )
    .unwrap();
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn fuzz_npz_samples_and_manifests() {
    let d = tmp("fuzz-npz");
    gen_glyphs(&d, 1, 500);
    let npz = d.join("glyph_0000.npz");
    let good = std::fs::read(&npz).unwrap();
    let mut r = runner(300);
    r.run(&mutated(good.clone()), |bytes| {
        std::fs::write(&npz, &bytes).unwrap();
        let _ = read_npz(&npz);
        let _ = idrag_train::read_samples(&npz, 2);
        Ok(())
    })
    .unwrap();
    std::fs::write(&npz, &good).unwrap();
    let manifest = std::fs::read_to_string(d.join("manifest.json")).unwrap();
    let mut r = runner(300);
    r.run(&mutated_json(&manifest), |text| {
        std::fs::write(d.join("manifest.json"), &text).unwrap();
        let _ = Manifest::load(&d);
        let _ = idrag_train::Dataset::load(&d);
        Ok(())
    })
    .unwrap();
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn fuzz_checkpoint_files() {
    // A copy of the shipped glyph checkpoint without its checksums, so that corrupt
    // bytes reach the burnpack and JSON readers themselves (with them, loading stops
    // at the checksum: tests/pipeline/hostile.rs).
    let d = tmp("fuzz-checkpoint");
    let src = repo().join("checkpoints/glyphs");
    let copy = |from: &Path, to: &Path| {
        std::fs::create_dir_all(to).unwrap();
        for e in std::fs::read_dir(from).unwrap().flatten() {
            if e.path().is_file() {
                std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
            }
        }
    };
    copy(&src, &d);
    let (_, epoch) = idrag_model::Checkpoint::latest_dir(&src).unwrap().unwrap();
    let name = epoch.file_name().unwrap();
    copy(&epoch, &d.join(name));
    let state_path = d.join(name).join("state.json");
    let mut state = json(&std::fs::read_to_string(&state_path).unwrap());
    state.as_object_mut().unwrap().remove("files");
    std::fs::write(&state_path, state.to_string()).unwrap();
    let device = burn::tensor::Device::flex();
    for file in ["decoder.bpk", "latents.bpk", "state.json", "latents.json"] {
        let p = d.join(name).join(file);
        let good = std::fs::read(&p).unwrap();
        let mut r = runner(if file.ends_with(".bpk") { 40 } else { 100 });
        r.run(&mutated(good.clone()), |bytes| {
            std::fs::write(&p, &bytes).unwrap();
            let _ = idrag_model::Checkpoint::load(&d, &device);
            Ok(())
        })
        .unwrap();
        std::fs::write(&p, &good).unwrap();
    }
    for file in ["config.json", "latest.json"] {
        let p = d.join(file);
        let good = std::fs::read_to_string(&p).unwrap();
        let mut r = runner(100);
        r.run(&mutated_json(&good), |text| {
            std::fs::write(&p, &text).unwrap();
            let _ = idrag_model::Checkpoint::load(&d, &device);
            Ok(())
        })
        .unwrap();
        std::fs::write(&p, &good).unwrap();
    }
    assert!(idrag_model::Checkpoint::load(&d, &device).is_ok());
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn fuzz_the_studio_request_handlers() {
    let st = Studio::start(&["--model", "circle"]);
    let id = json(&st.call("POST", "/api/sessions", None).1)["session"]
        .as_str()
        .unwrap()
        .to_string();
    let edit = r#"{"spec": {"constraints": [{"kind": "drag", "source": [0.5, 0], "target": [0.6, 0], "terms": {"level_set": 1, "curvature": {"weight": 0.01, "alpha": 1}}}], "solver": {"iterations": 50}}, "with_baseline": true}"#;
    let pick = r#"{"x": 0.5, "y": 0.0}"#;
    let queries = prop::sample::select(vec![
        "size=0",
        "size=100000",
        "size=-1",
        "orbit=1e308",
        "elevation=NaN",
        "resolution=0",
        "resolution=99999999999999999999",
        "variant=nope",
        "distance=0",
        "size=64&resolution=16",
        "x",
        "",
        "size=64&size=65",
    ]);
    let mut r = runner(120);
    r.run(
        &(
            prop_oneof![mutated_json(edit), mutated_json(pick)],
            0..3usize,
            queries,
        ),
        |(body, target, query)| {
            let (method, path, body) = match target {
                0 => ("POST", format!("/api/sessions/{id}/edit"), Some(body)),
                1 => ("POST", format!("/api/sessions/{id}/pick"), Some(body)),
                _ => ("GET", format!("/api/sessions/{id}/view?{query}"), None),
            };
            let (status, text) = st.call(method, &path, body.as_deref());
            prop_assert!(
                status < 500 || status == 503,
                "{method} {path}: {status} {text}"
            );
            if status >= 400 {
                prop_assert!(
                    text.contains("\"error\""),
                    "{status} without a message: {text}"
                );
            }
            // Do not let a long accepted edit hold the next case's 409s.
            st.call("DELETE", &format!("/api/sessions/{id}/job"), None);
            Ok(())
        },
    )
    .unwrap();
    assert_eq!(st.call("GET", "/api/model", None).0, 200);
}

#[test]
fn fuzz_the_studio_with_hostile_headers() {
    let st = Studio::start(&["--model", "circle"]);
    let local = ["localhost", "127.0.0.1:9", "[::1]:8", "LOCALHOST:80"];
    let foreign = [
        "evil",
        "evil.com:80",
        "127.0.0.1.evil.io",
        "localhost.evil",
        "[::1",
        "null",
    ];
    let host = prop::sample::select([&local[..], &foreign[..], &[""]].concat());
    let types = prop::sample::select(vec![
        "application/json",
        "application/json; charset=utf-8",
        "text/plain",
        "application/x-www-form-urlencoded",
        "multipart/form-data; boundary=x",
        "",
    ]);
    let junk = prop::collection::vec(32u8..127, 0..64)
        .prop_map(|b| String::from_utf8(b).unwrap().replace(':', ""));
    runner(60)
        .run(
            &(host.clone(), host, types, any::<bool>(), junk),
            |(h, o, t, post, junk)| {
                let mut headers = String::new();
                if !h.is_empty() {
                    headers += &format!("Host: {h}\r\n");
                }
                if !o.is_empty() {
                    headers += &format!("Origin: http://{o}\r\n");
                }
                if !t.is_empty() {
                    headers += &format!("Content-Type: {t}\r\n");
                }
                headers += &format!("X-Junk: {junk}\r\n");
                let (method, path) = if post {
                    ("POST", "/api/sessions")
                } else {
                    ("GET", "/api/model")
                };
                let req = format!(
                    "{method} {path} HTTP/1.1\r\n{headers}Content-Length: 2\r\nConnection: close\r\n\r\n{{}}"
                );
                let (got, body) = raw_http(&st.addr, req.as_bytes());
                let ok = |v: &str| v.is_empty() || local.contains(&v);
                let want = if !ok(h) || !ok(o) {
                    403
                } else if post && !t.starts_with("application/json") {
                    415
                } else {
                    200
                };
                // 503: the session cap, which only a request let through can meet.
                prop_assert!(
                    got == want || (want == 200 && got == 503),
                    "{method} {headers:?}: {got} {body}"
                );
                prop_assert!(got == 200 || json(&body)["error"].is_string(), "{body}");
                Ok(())
            },
        )
        .unwrap();
}

/// A random 3D operator tree (issue 26): primitives under warps, per-axis and
/// mirrored scales, Booleans, blends and offsets.
fn operator_tree() -> impl Strategy<Value = serde_json::Value> {
    use serde_json::json;
    let leaf = prop_oneof![
        (0.1..0.6f64).prop_map(|r| json!({"op": "sphere", "radius": r})),
        (0.02..0.6f64, 0.02..0.6f64, 0.02..0.6f64)
            .prop_map(|(a, b, c)| json!({"op": "box", "half": [a, b, c]})),
        (0.2..0.5f64, 0.02..0.15f64)
            .prop_map(|(a, b)| json!({"op": "torus", "major": a, "minor": b})),
        (0.05..0.4f64, 0.05..0.6f64)
            .prop_map(|(r, h)| json!({"op": "capped_cylinder", "radius": r, "half_height": h})),
    ];
    let axis = prop_oneof![Just("x"), Just("y"), Just("z")];
    leaf.prop_recursive(4, 12, 2, move |inner| {
        let axis = axis.clone();
        prop_oneof![
            (inner.clone(), -0.3..0.3f64, -0.3..0.3f64, -0.3..0.3f64).prop_map(|(c, x, y, z)| {
                json!({"op": "translate", "by": [x, y, z], "child": c})
            }),
            (inner.clone(), axis.clone(), -3.0..3.0f64)
                .prop_map(|(c, a, t)| json!({"op": "rotate", "axis": a, "angle": t, "child": c})),
            (inner.clone(), prop_oneof![0.5..1.5f64, -1.5..-0.5f64])
                .prop_map(|(c, k)| json!({"op": "scale", "by": k, "child": c})),
            (
                inner.clone(),
                prop::array::uniform3(prop_oneof![0.5..1.5f64, -1.5..-0.5f64])
            )
                .prop_map(|(c, k)| json!({"op": "scale", "by": k, "child": c})),
            (inner.clone(), -30.0..30.0f64)
                .prop_map(|(c, k)| json!({"op": "twist", "k": k, "child": c})),
            (inner.clone(), -20.0..20.0f64)
                .prop_map(|(c, k)| json!({"op": "bend", "k": k, "child": c})),
            (inner.clone(), -5.0..5.0f64)
                .prop_map(|(c, k)| json!({"op": "shear", "k": k, "child": c})),
            (inner.clone(), axis).prop_map(|(c, a)| json!({"op": "mirror", "axis": a, "child": c})),
            (inner.clone(), 0.0..0.05f64)
                .prop_map(|(c, r)| json!({"op": "round", "radius": r, "child": c})),
            (inner.clone(), 0.01..0.05f64)
                .prop_map(|(c, t)| json!({"op": "shell", "thickness": t, "child": c})),
            (inner.clone(), inner.clone())
                .prop_map(|(a, b)| json!({"op": "union", "children": [a, b]})),
            (inner.clone(), inner.clone())
                .prop_map(|(a, b)| json!({"op": "difference", "a": a, "b": b})),
            (inner.clone(), inner.clone(), 0.02..0.2f64)
                .prop_map(|(a, b, k)| json!({"op": "smooth_union", "children": [a, b], "k": k})),
            (inner.clone(), inner, -0.5..1.5f64)
                .prop_map(|(a, b, t)| json!({"op": "lerp", "a": a, "b": b, "t": t})),
        ]
    })
}

#[test]
fn fuzz_the_adaptive_mesher_against_the_dense_one_on_operator_trees() {
    use idrag_mesh::{MeshOptions, ZeroSet, mesh_zero_set};
    runner(60)
        .run(&operator_tree(), |shape| {
            let file = serde_json::json!({"name": "t", "dim": 3, "params": [], "shape": shape});
            let model = idrag_shape::Model::from_json(&file.to_string()).unwrap();
            let sdf = idrag_shape::ProceduralSdf::new(&model, &[]);
            let mesh = |opts: MeshOptions| match mesh_zero_set(&sdf, &opts, &mut |_| {}) {
                Ok(m) => match m.zero_set {
                    ZeroSet::Surface(s) => Some(s),
                    ZeroSet::Contour(_) => unreachable!("a 3D tree"),
                },
                Err(_) => None,
            };
            let (adaptive, dense) = (mesh(MeshOptions::at(40)), mesh(MeshOptions::dense(40)));
            match (adaptive, dense) {
                (Some(a), Some(d)) => {
                    prop_assert_eq!(a.faces.len(), d.faces.len(), "{}", file);
                    prop_assert_eq!(&a.vertices, &d.vertices, "{}", file);
                }
                (a, d) => prop_assert_eq!(a.is_some(), d.is_some(), "{}", file),
            }
            Ok(())
        })
        .unwrap();
}
