//! Edits with known answers (issue "Drag editing", Tests).

use crate::*;
use idrag_field::{Field, NeuralField, ProceduralField, probe};
use idrag_shape::families::builtin;

fn field(name: &str, overrides: &[(&str, f64)]) -> ProceduralField {
    let m = builtin(name).unwrap();
    let o: Vec<(String, f64)> = overrides.iter().map(|(n, v)| (n.to_string(), *v)).collect();
    let theta = m.with_overrides(&o).unwrap();
    ProceduralField::new(m, theta)
}

/// A shipped example's text, by its path in the repository, read from the package
/// folder `cargo test` gives this binary: `include_str!` would record its absolute
/// path, tying a cached build to the clone that made it.
fn example(path: &str) -> &'static str {
    let dir = std::env::var_os("CARGO_MANIFEST_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| env!("CARGO_MANIFEST_DIR").into());
    let file = dir.join("../..").join(path);
    let text = std::fs::read_to_string(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
    Box::leak(text.into_boxed_str())
}

fn edit(f: &impl EditField, json: &str, baseline: bool) -> EditResult {
    let options = SolveOptions {
        method: Method::baseline_if(baseline),
        ..Default::default()
    };
    solve(f, &EditSpec::from_json(json).unwrap(), options).unwrap()
}

#[test]
fn dragging_a_circle_outward_grows_its_radius_by_the_drag_length() {
    let f = field("circle", &[("radius", 0.3)]);
    let e = edit(
        &f,
        r#"{"constraints": [{"kind": "drag", "source": [0.0, 0.3], "target": [0.0, 0.42],
             "terms": {"orientation": 0.01, "curvature": 0.01}}],
           "solver": {"iterations": 1500}, "freeze": ["cx", "cy"]}"#,
        false,
    );
    assert!((e.theta[0] - 0.42).abs() < 2e-3, "radius {}", e.theta[0]);
    assert!(e.report.energy_after < e.report.energy_before);
    assert!(e.report.constraints[0].residual < 2e-3);
}

/// `alpha: offset` asks for the curvature of the surface moved by the drag's normal
/// distance: a circle of radius 0.3 dragged out by 0.06 at (0.3, 0) grows to 0.36
/// in place (κ 1/0.36), where α = 1 keeps κ = 1/0.3 and moves the circle instead.
#[test]
fn an_offset_curvature_target_grows_a_circle_where_alpha_one_moves_it() {
    let f = field("circle", &[("radius", 0.3)]);
    let run = |alpha: &str| {
        edit(
            &f,
            &format!(
                r#"{{"constraints": [{{"kind": "drag", "source": [0.3, 0.0], "target": [0.36, 0.0],
                     "terms": {{"curvature": {{"weight": 1.0, "alpha": {alpha}}}}}}}]}}"#
            ),
            false,
        )
    };
    let names = f.theta_names();
    let at = |e: &EditResult, name: &str| e.theta[names.iter().position(|n| n == name).unwrap()];
    let offset = run(r#""offset""#);
    let c = &offset.report.constraints[0];
    assert!((c.curvature_target[0] - 1.0 / 0.36).abs() < 1e-6, "{c:?}");
    assert!(
        (at(&offset, "radius") - 0.36).abs() < 1e-4,
        "{:?}",
        offset.theta
    );
    assert!(at(&offset, "cx").abs() < 1e-4, "{:?}", offset.theta);
    let kept = run("1.0");
    assert!((kept.report.constraints[0].curvature_target[0] - 1.0 / 0.3).abs() < 1e-6);
    assert!((at(&kept, "radius") - 0.3).abs() < 1e-4, "{:?}", kept.theta);
    assert!((at(&kept, "cx") - 0.06).abs() < 1e-4, "{:?}", kept.theta);
    for e in [&offset, &kept] {
        assert!(e.report.constraints[0].residual < 1e-6);
    }
    let bad = EditSpec::from_json(
        r#"{"constraints": [{"kind": "drag", "source": [0.3, 0.0], "target": [0.36, 0.0],
             "terms": {"curvature": {"weight": 1.0, "alpha": "bigger"}}}]}"#,
    )
    .unwrap_err()
    .to_string();
    assert!(bad.contains("alpha `bigger` is neither a number"), "{bad}");
    // A misspelt field is named, not ignored.
    let misspelt = EditSpec::from_json(
        r#"{"constraints": [{"kind": "drag", "source": [0.3, 0.0], "target": [0.36, 0.0],
             "terms": {"curvature": {"weight": 1.0, "alpah": 2.0}}}]}"#,
    )
    .unwrap_err()
    .to_string();
    assert!(misspelt.contains("unknown field `alpah`"), "{misspelt}");
    // An inward drag past the centre of curvature (1 + κd = 1 − 0.28/0.3 < 0.2): the
    // offset target is held at 5κ, and the report says so; a drag short of it is not
    // noted.
    let past = |target: f64| {
        edit(
            &f,
            &format!(
                r#"{{"constraints": [{{"kind": "drag", "source": [0.3, 0.0], "target": [{target}, 0.0],
                     "terms": {{"curvature": {{"weight": 1.0, "alpha": "offset"}}}}}}], "solver": {{"iterations": 5}}}}"#
            ),
            false,
        )
    };
    let clamped = past(0.02);
    assert!(
        (clamped.report.constraints[0].curvature_target[0] - 5.0 / 0.3).abs() < 1e-9,
        "{:?}",
        clamped.report.constraints[0]
    );
    assert!(
        clamped
            .report
            .notes
            .iter()
            .any(|n| n.contains("constraints[0]: alpha \"offset\"") && n.contains("held at 5κ")),
        "{:?}",
        clamped.report.notes
    );
    assert!(!past(0.25).report.notes.iter().any(|n| n.contains("offset")));
}

/// `solver.trust_radius`: within one increment θ moves at most the radius (in units
/// of each parameter's range), so one increment stops short; more increments land.
#[test]
fn a_trust_radius_bounds_each_increment_s_move() {
    let f = field("circle", &[("radius", 0.3)]);
    let (lo, hi) = f.theta_bounds().unwrap()[0];
    let radius = 0.02;
    let run = |steps: usize| {
        edit(
            &f,
            &format!(
                r#"{{"constraints": [{{"kind": "drag", "source": [0.0, 0.3], "target": [0.0, 0.36]}}],
                   "solver": {{"continuation": "off", "steps": {steps}, "trust_radius": {radius}}},
                   "freeze": ["cx", "cy"]}}"#
            ),
            false,
        )
    };
    let one = run(1);
    let moved = one.theta[0] - 0.3;
    assert!(
        (moved - radius * (hi - lo)).abs() < 1e-9,
        "moved {moved}, range {}",
        hi - lo
    );
    assert!(one.report.constraints[0].residual > 0.01);
    let steps = (0.06 / (radius * (hi - lo))).ceil() as usize + 1;
    let many = run(steps);
    assert!(
        many.report.constraints[0].residual < 1e-6,
        "{steps} steps: {:?}",
        many.theta
    );
    let refused = solve(
        &f,
        &EditSpec::from_json(
            r#"{"constraints": [{"kind": "drag", "source": [0.0, 0.3], "target": [0.0, 0.36]}],
               "solver": {"trust_radius": -1}}"#,
        )
        .unwrap(),
        SolveOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(refused.contains("solver.trust_radius"), "{refused}");
}

#[test]
fn each_stopping_rule_fires_and_the_report_says_which() {
    let f = field("circle", &[("radius", 0.3)]);
    let spec = |solver: &str| {
        format!(
            r#"{{"constraints": [{{"kind": "drag", "source": [0.0, 0.3], "target": [0.0, 0.42]}}],
               "solver": {solver}, "freeze": ["cx", "cy"]}}"#
        )
    };
    let full = edit(
        &f,
        &spec(r#"{"method": "adam", "iterations": 3000, "learning_rate": 0.003}"#),
        false,
    );
    assert_eq!(full.report.stop_reason, StopReason::Iterations);
    // An absolute energy threshold: stops as soon as E ≤ 1e-8, well before the cap.
    let e = edit(
        &f,
        &spec(
            r#"{"method": "adam", "iterations": 3000, "learning_rate": 0.003, "stop_energy": 1e-8}"#,
        ),
        false,
    );
    assert_eq!(e.report.stop_reason, StopReason::EnergyThreshold);
    assert!(e.report.energy_after <= 1e-8, "{}", e.report.energy_after);
    assert!(e.report.iterations < 3000, "{}", e.report.iterations);
    // A step test: Adam moves the radius by about the learning rate (0.003 of the
    // circle's range 0.45 is 0.0067) until it is at the target, where it rings down.
    let e = edit(
        &f,
        &spec(
            r#"{"method": "adam", "iterations": 3000, "learning_rate": 0.003, "stop_step": 1e-4}"#,
        ),
        false,
    );
    assert_eq!(e.report.stop_reason, StopReason::SmallStep);
    assert!(
        e.report.iterations < 3000 && e.report.iterations > 10,
        "{}",
        e.report.iterations
    );
    assert!((e.theta[0] - 0.42).abs() < 5e-3, "radius {}", e.theta[0]);
    let err = solve(
        &f,
        &EditSpec::from_json(&spec(r#"{"stop_energy": -1}"#)).unwrap(),
        SolveOptions::default(),
    )
    .unwrap_err();
    assert!(err.to_string().contains("solver.stop_energy"), "{err}");
}

#[test]
fn relative_curvature_is_the_weight_divided_by_the_source_s_curvature_scale() {
    // Fig. 9a's source on a petal (κ₁ ≈ 1.56): relative curvature is exactly the
    // absolute term with weight w / s², s = max(|κ⁰|, 1).
    let f = field("flower", &[]);
    let text = example("examples/figures/fig9a-flower-tangential.json");
    let mut spec = EditSpec::from_json(text).unwrap();
    spec.solver.iterations = Some(300);
    let w = spec.constraints[0]
        .terms()
        .curvature
        .as_ref()
        .unwrap()
        .weight();
    let mut relative = spec.clone();
    let ConstraintSpec::Drag { terms, .. } = &mut relative.constraints[0] else {
        panic!("fig. 9a drags")
    };
    terms.curvature = Some(CurvatureSpec::Full {
        weight: w,
        alpha: crate::Alpha::Scale(1.0),
        relative: true,
    });
    let rel = solve(&f, &relative, SolveOptions::default()).unwrap();
    let c = &rel.report.constraints[0];
    let s = c
        .curvature_target
        .iter()
        .fold(1.0f64, |m, k| m.max(k.abs()));
    assert!(s > 1.2, "a curved source: {s}");
    assert!(
        (c.weights.curvature - w / (s * s)).abs() < 1e-12 * w,
        "{}",
        c.weights.curvature
    );
    assert!(
        rel.report
            .notes
            .iter()
            .any(|n| n.contains("relative curvature"))
    );
    let ConstraintSpec::Drag { terms, .. } = &mut spec.constraints[0] else {
        unreachable!()
    };
    terms.curvature = Some(CurvatureSpec::Weight(w / (s * s)));
    let abs = solve(&f, &spec, SolveOptions::default()).unwrap();
    for (a, b) in abs.theta.iter().zip(&rel.theta) {
        assert!((a - b).abs() < 1e-9, "{a} vs {b}");
    }
}

#[test]
fn a_tangential_drag_on_an_ellipse_tip_moves_the_tip_with_curvature_and_not_with_the_baseline() {
    // Ellipse 0.45 × 0.25 (radius 0.25 stretched 1.8 in x): tip at (0.45, 0).
    let f = field("ellipse", &[("radius", 0.25), ("sx", 1.8), ("sy", 1.0)]);
    let spec = r#"{"constraints": [{"kind": "drag", "source": [0.45, 0.0], "target": [0.45, 0.08],
         "terms": {"level_set": 1.0, "curvature": 0.01}}],
       "solver": {"iterations": 1500}}"#;
    let k_tip = probe(&f, &f.theta0(), &[vec![0.45, 0.0]])[0].curvatures[0];
    let ours = edit(&f, spec, false);
    let base = edit(&f, spec, true);
    // Ours: the tip (and its curvature) arrive at the target.
    let k_ours = ours.report.constraints[0].curvature_after[0];
    let k_base = base.report.constraints[0].curvature_after[0];
    eprintln!(
        "ours {:?} κ {k_ours}; baseline {:?} κ {k_base}; tip κ {k_tip}",
        ours.theta, base.theta
    );
    assert!(
        ours.report.constraints[0].residual < 2e-3,
        "{:?}",
        ours.report.constraints[0]
    );
    assert!(
        (k_ours - k_tip).abs() < 0.05 * k_tip,
        "ours κ {k_ours} vs tip {k_tip}"
    );
    // Ours carries the tip along (the centre follows the drag); the baseline barely moves it.
    assert!(
        ours.theta[4] > 3.0 * base.theta[4].abs() && ours.theta[4] > 0.02,
        "cy {} vs {}",
        ours.theta[4],
        base.theta[4]
    );
    // The baseline meets the level set with whatever part of the boundary is nearest:
    // the curvature at the target is far from the tip's.
    assert!(base.report.constraints[0].residual < 2e-3);
    assert!(
        (k_base - k_tip).abs() > 0.15 * k_tip,
        "baseline κ {k_base} vs tip {k_tip}"
    );
}

#[test]
fn a_pin_holds_its_point_while_a_drag_changes_the_shape() {
    let f = field("ellipse", &[("radius", 0.25), ("sx", 1.2), ("sy", 1.0)]);
    let e = edit(
        &f,
        r#"{"constraints": [
              {"kind": "drag", "source": [0.3, 0.0], "target": [0.4, 0.0]},
              {"kind": "pin", "point": [-0.3, 0.0], "terms": {"orientation": 0.01}}],
            "solver": {"iterations": 1500}}"#,
        false,
    );
    let pin = &e.report.constraints[1];
    assert!(pin.residual < 1e-3, "pin residual {}", pin.residual);
    assert!(e.report.constraints[0].residual < 2e-3);
    let changed = e
        .theta
        .iter()
        .zip(&e.report.theta0)
        .any(|(a, b)| (a - b).abs() > 0.01);
    assert!(changed);
}

#[test]
fn a_floating_curvature_constraint_keeps_its_curvature() {
    let f = field("ellipse", &[("radius", 0.25), ("sx", 1.5), ("sy", 1.0)]);
    let e = edit(
        &f,
        r#"{"constraints": [
              {"kind": "drag", "source": [0.0, 0.25], "target": [0.0, 0.3]},
              {"kind": "floating", "point": [0.375, 0.0], "terms": {"curvature": 0.01}}],
            "solver": {"iterations": 1500}, "freeze": ["cx", "cy"]}"#,
        false,
    );
    let fl = &e.report.constraints[1];
    let (k0, k1) = (fl.curvature_target[0], fl.curvature_after[0]);
    assert!((k1 - k0).abs() < 0.05 * k0.abs(), "floating κ {k1} vs {k0}");
    assert!(e.report.constraints[0].residual < 2e-3);
    assert!(fl.final_position.is_some());
}

/// A point of a 2D field's zero set on the line `y`: walk along x from the origin
/// until f changes sign, then bisect.
fn surface_point(f: &impl Field, y: f64) -> [f64; 2] {
    let th = f.theta0();
    let mut a = 0.0;
    let (mut lo, mut hi) = (0.0, 0.0);
    while a < 1.0 {
        if f.value(&th, &[a, y]).signum() != f.value(&th, &[a + 0.01, y]).signum() {
            (lo, hi) = (a, a + 0.01);
            break;
        }
        a += 0.01;
    }
    assert!(
        hi > 0.0,
        "the random decoder has no zero crossing on the test line"
    );
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if f.value(&th, &[lo, y]).signum() == f.value(&th, &[mid, y]).signum() {
            lo = mid
        } else {
            hi = mid
        }
    }
    [0.5 * (lo + hi), y]
}

#[test]
fn an_edit_on_a_decoder_lowers_the_energy_and_moves_the_surface() {
    let cfg = idrag_model::DecoderConfig::new(2)
        .with_hidden(32)
        .with_layers(2)
        .with_latent(4);
    let dec = cfg.init(&burn::tensor::Device::flex(), 3);
    let f = NeuralField::new(dec.to_plain(), vec![0.2, -0.1, 0.3, 0.05]);
    let th = f.theta0();
    let p = surface_point(&f, 0.1);
    let spec = format!(
        r#"{{"constraints": [{{"kind": "drag", "source": [{}, {}], "target": [{}, {}], "terms": {{"curvature": 0.01}}}}],
            "solver": {{"iterations": 300}}}}"#,
        p[0],
        p[1],
        p[0] + 0.03,
        p[1]
    );
    let e = edit(&f, &spec, false);
    assert!(
        e.report.energy_after < 0.1 * e.report.energy_before,
        "{} -> {}",
        e.report.energy_before,
        e.report.energy_after
    );
    assert!(
        f.value(&e.theta, &[p[0] + 0.03, p[1]]).abs()
            < 0.1 * f.value(&th, &[p[0] + 0.03, p[1]]).abs()
    );
}

#[test]
fn bad_edit_files_name_the_field() {
    let f = field("circle", &[("radius", 0.3)]);
    let err = |json: &str| match EditSpec::from_json(json) {
        Err(e) => e.to_string(),
        Ok(s) => solve(&f, &s, SolveOptions::default())
            .unwrap_err()
            .to_string(),
    };
    let e = err(r#"{"constraints": [{"kind": "shove", "point": [0.3, 0]}]}"#);
    assert!(e.contains("shove"), "{e}");
    let e = err(r#"{"constraints": [{"kind": "pin", "point": [0.3, 0, 0]}]}"#);
    assert!(
        e.contains("constraints[0].point") && e.contains("2D"),
        "{e}"
    );
    let e = err(r#"{"constraints": [{"kind": "drag", "source": [0.0, 0.0], "target": [0.1, 0]}]}"#);
    assert!(
        e.contains("constraints[0].source") && e.contains("not on the surface"),
        "{e}"
    );
    let e = err(r#"{"constraints": [{"kind": "pin", "point": [0.3, 0], "colour": 1}]}"#);
    assert!(e.contains("colour"), "{e}");
    let e = err(r#"{"constraints": [{"kind": "pin", "point": [0.3, NaN]}]}"#);
    assert!(e.contains("line 1"), "{e}");
    let e = err(r#"{"constraints": [{"kind": "pin", "point": [0.3, 0]}], "freeze": ["radiuz"]}"#);
    assert!(e.contains("radiuz") && e.contains("radius"), "{e}");
    // A direction without length names no line to project along.
    let e = err(
        r#"{"constraints": [{"kind": "drag", "source": [0.3, 0], "target": [0.4, 0], "direction": [0, 0]}]}"#,
    );
    assert!(
        e.contains("constraints[0].direction") && e.contains("no length"),
        "{e}"
    );
    // α outside its range, a settings object written as a list, and a setting the
    // chosen method does not read are refused, each naming itself.
    let drag = r#"{"kind": "drag", "source": [0.3, 0], "target": [0.4, 0]"#;
    let e = err(&format!(
        r#"{{"constraints": [{drag}, "terms": {{"curvature": {{"weight": 1, "alpha": -1e5}}}}}}]}}"#
    ));
    assert!(e.contains("alpha -100000 is outside -10..=10"), "{e}");
    let edge = format!(
        r#"{{"constraints": [{drag}, "terms": {{"curvature": {{"weight": 1, "alpha": -10}}}}}}]}}"#
    );
    assert!(
        EditSpec::from_json(&edge).is_ok(),
        "α = −10 is within the range"
    );
    let e = err(&format!(
        r#"{{"constraints": [{drag}}}], "latent_prior": [1e-5]}}"#
    ));
    assert!(
        e.contains("latent_prior must be an object") && e.contains("not a list"),
        "{e}"
    );
    let e = err(&format!(
        r#"{{"constraints": [{drag}, "terms": [1, 0]}}]}}"#
    ));
    assert!(e.contains("constraints[0].terms must be an object"), "{e}");
    for (solver, field, method) in [
        (r#"{"learning_rate": 0.01}"#, "learning_rate", "adam"),
        (
            r#"{"method": "lm", "stop_window": 5}"#,
            "stop_window",
            "adam",
        ),
        (
            r#"{"method": "adam", "trust_radius": 0.1}"#,
            "trust_radius",
            "lm",
        ),
        (
            r#"{"method": "adam", "latent_scale": "spread"}"#,
            "latent_scale",
            "lm",
        ),
    ] {
        let e = err(&format!(
            r#"{{"constraints": [{drag}}}], "solver": {solver}}}"#
        ));
        assert!(
            e.contains(&format!("solver.{field}"))
                && e.contains(&format!("read by the {method} method only")),
            "{e}"
        );
    }
    // A point slightly off the surface is projected, and the report says so.
    let s = EditSpec::from_json(
        r#"{"constraints": [{"kind": "pin", "point": [0.31, 0]}], "solver": {"iterations": 2}}"#,
    )
    .unwrap();
    let r = solve(&f, &s, SolveOptions::default()).unwrap();
    assert!(r.report.notes[0].contains("projected"));
    assert!((r.constraints[0].source[0] - 0.3).abs() < 1e-9);
}

#[test]
fn a_multi_step_drag_walks_the_target_in_increments() {
    let f = field("circle", &[("radius", 0.3)]);
    let e = edit(
        &f,
        r#"{"constraints": [{"kind": "drag", "source": [0.3, 0.0], "target": [0.45, 0.0]}],
           "solver": {"method": "adam", "iterations": 400, "learning_rate": 0.003, "steps": 3}, "freeze": ["cx", "cy"]}"#,
        false,
    );
    assert_eq!(e.report.steps, 3);
    assert_eq!(e.report.iterations, 1200);
    assert!((e.theta[0] - 0.45).abs() < 2e-3, "radius {}", e.theta[0]);
    // A drag source given off the surface with a direction is projected along it.
    let s = EditSpec::from_json(
        r#"{"constraints": [{"kind": "drag", "source": [0.0, 0.32], "direction": [0.0, 1.0], "target": [0.0, 0.35]}],
           "solver": {"iterations": 2}}"#,
    )
    .unwrap();
    let r = solve(&f, &s, SolveOptions::default()).unwrap();
    assert!(
        (r.constraints[0].source[1] - 0.3).abs() < 1e-9 && r.constraints[0].source[0].abs() < 1e-12
    );
}

// Every derivative path through the public conformance suite (crate::conformance):
// against the reference path and against finite differences of its own energy.
use crate::conformance::{Tolerance, decoder_cases, procedural_cases};
use burn_backend::FloatDType;

const EXACT: Tolerance = Tolerance {
    agree: 1e-8,
    differences: Some(1e-5),
};

energy_path_conformance!(
    the_reference_path_conforms_on_procedural_models,
    procedural_cases(),
    |f, _cs, _b| Box::new(BurnPath {
        field: f,
        fast: false,
        dtype: FloatDType::F64
    }),
    EXACT
);
energy_path_conformance!(
    the_reference_path_conforms_on_decoders,
    decoder_cases(),
    |f, _cs, _b| Box::new(BurnPath {
        field: f,
        fast: false,
        dtype: FloatDType::F64
    }),
    EXACT
);
energy_path_conformance!(
    the_fast_path_conforms_on_decoders,
    decoder_cases(),
    |f, _cs, _b| Box::new(BurnPath {
        field: f,
        fast: true,
        dtype: FloatDType::F64
    }),
    EXACT
);
energy_path_conformance!(
    the_f64_kernel_conforms_on_decoders,
    decoder_cases(),
    |f, cs, b| Box::new(KernelPath::<f64>::new(&f.mlp, cs, b)),
    EXACT
);
energy_path_conformance!(
    the_f32_kernel_conforms_on_decoders,
    decoder_cases(),
    |f, cs, b| Box::new(KernelPath::<f32>::new(&f.mlp, cs, b)),
    Tolerance {
        agree: 2e-3,
        differences: None
    }
);
energy_path_conformance!(
    the_procedural_jets_conform,
    procedural_cases(),
    |f, cs, _b| Box::new(ProceduralPath::new(&f.model, cs)),
    EXACT
);
// The path each field hands the solver by default (kernel f32 for decoders, jets
// for procedural models).
energy_path_conformance!(
    the_default_paths_conform,
    procedural_cases(),
    |f, cs, b| f.energy_path(cs, &SolverSpec::default(), b).unwrap(),
    EXACT
);
energy_path_conformance!(
    the_default_decoder_path_conforms,
    decoder_cases(),
    |f, cs, b| f.energy_path(cs, &SolverSpec::default(), b).unwrap(),
    Tolerance {
        agree: 2e-3,
        differences: None
    }
);

/// Fig. 9a (examples/figures/fig9a-flower-tangential.json): a drag tangential to a
/// petal leaves the flower as it was with the baseline (the target is already on
/// the surface), and turns it in the drag's direction with the curvature term
/// (drag toward +z: negative `rotation` in the model's convention).
#[test]
fn fig9a_a_tangential_drag_turns_the_flower_only_with_curvature() {
    let f = field("flower", &[]);
    let spec = example("examples/figures/fig9a-flower-tangential.json");
    let ours = edit(&f, spec, false);
    let base = edit(&f, spec, true);
    let names = f.theta_names();
    let rot = names.iter().position(|n| n == "rotation").unwrap();
    let moved = |e: &EditResult| {
        e.theta
            .iter()
            .zip(f.theta0())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    };
    eprintln!("ours {:?}\nbase {:?}", ours.theta, base.theta);
    assert!(ours.theta[rot] < -0.03, "ours rotation {}", ours.theta[rot]);
    assert!(
        moved(&base) < 0.02,
        "the baseline changed the flower: {:?}",
        base.theta
    );
    let c = &ours.report.constraints[0];
    assert!(c.residual < 1e-3, "{c:?}");
    assert!(
        (c.curvature_after[0] - c.curvature_target[0]).abs() < 0.05 * c.curvature_target[0],
        "{c:?}"
    );
}

/// Fig. 9d (examples/figures/fig9d-snowman-floating-neck.json): the body's and the
/// head's heights are separate parameters, so dragging the body down leaves the
/// head where it was; a floating curvature constraint on the neck (kept on the
/// surface by its level-set term) carries the head down with the body. The sizes
/// are frozen: free, the optimiser keeps the neck's curvature by resizing the head.
#[test]
fn fig9d_a_floating_neck_constraint_carries_the_head_with_the_body() {
    let f = field("snowman", &[]);
    let spec = example("examples/figures/fig9d-snowman-floating-neck.json");
    let names = f.theta_names();
    let at = |n: &str| names.iter().position(|m| m == n).unwrap();
    let (body, head) = (at("body_y"), at("head_y"));
    let with = edit(&f, spec, false);
    let mut without = EditSpec::from_json(spec).unwrap();
    without.constraints.truncate(1);
    let without = solve(&f, &without, SolveOptions::default()).unwrap();
    let t0 = f.theta0();
    let (db_with, dh_with) = (with.theta[body] - t0[body], with.theta[head] - t0[head]);
    let (db_without, dh_without) = (
        without.theta[body] - t0[body],
        without.theta[head] - t0[head],
    );
    eprintln!("with: body {db_with} head {dh_with}; without: body {db_without} head {dh_without}");
    assert!(db_with < -0.06 && db_without < -0.06, "the body moved down");
    assert!(
        dh_with < 0.8 * db_with,
        "the head follows: {dh_with} vs {db_with}"
    );
    assert!(
        dh_without.abs() < 0.1 * db_without.abs(),
        "alone, the head stays: {dh_without}"
    );
}

/// Fig. 3 (examples/figures/fig3-emoji-smile-{more,less}.json): a pin on the lower
/// lip with the curvature scale α makes the mouth's curve tighter (α = 1.6) or
/// flatter (α = 0.5), and the lip stays where it was.
#[test]
fn fig3_the_curvature_scale_makes_the_emoji_smile_more_or_less() {
    let f = field("emoji", &[]);
    let mut seen = Vec::new();
    for (spec, alpha) in [
        (example("examples/figures/fig3-emoji-smile-more.json"), 1.6),
        (example("examples/figures/fig3-emoji-smile-less.json"), 0.5),
    ] {
        let e = edit(&f, spec, false);
        let c = &e.report.constraints[0];
        let (k0, k) = (c.curvature_before[0], c.curvature_after[0]);
        assert!(
            (k - alpha * k0).abs() < 0.05 * (alpha * k0).abs(),
            "α {alpha}: κ {k0} -> {k}"
        );
        assert!(c.residual < 5e-3, "the lip moved: {c:?}");
        seen.push(k.abs());
        seen.push(k0.abs());
    }
    assert!(
        seen[0] > 1.4 * seen[1] && seen[2] < 0.6 * seen[3],
        "{seen:?}"
    );
}

/// Fig. 8 (examples/figures/fig8-rounded-corner-steps.json, on `rounded-rect` with
/// hx = 0.25, hy = 0.2): dragging a point of the rounded corner far to the right
/// fails in one step (the target sits by the flat side, which the corner's
/// parameters do not reach: the iterates collapse the corner and end above the
/// starting energy, so the solver keeps its best iterate and says so; the point does
/// not arrive) and succeeds in 6 steps (the corner arrives with its curvature).
#[test]
fn fig8_a_long_drag_fails_in_one_step_and_succeeds_in_several() {
    let f = field("rounded-rect", &[("hx", 0.25), ("hy", 0.2)]);
    let text = example("examples/figures/fig8-rounded-corner-steps.json");
    let stepped = edit(&f, text, false);
    let mut one = EditSpec::from_json(text).unwrap();
    one.solver.steps = 1;
    let one = solve(&f, &one, SolveOptions::default()).unwrap();
    let (c1, c6) = (&one.report.constraints[0], &stepped.report.constraints[0]);
    let k0 = c6.curvature_target[0];
    assert!(
        c1.residual > 10.0 * c6.residual.max(2e-3),
        "one step reached the target: {c1:?}"
    );
    assert!(
        one.report
            .notes
            .iter()
            .any(|n| n.contains("kept the best iterate")),
        "{:?}",
        one.report.notes
    );
    assert!(c6.residual < 2e-3, "{c6:?}");
    assert!((c6.curvature_after[0] - k0).abs() < 0.05 * k0, "{c6:?}");
}

/// Fig. 1 (examples/figures/fig1-flower-close.json): dragging a point of a petal
/// up and inward closes the flower; the level-set term alone does it largely by
/// inflating the petals, the curvature term closes it more with less inflation.
#[test]
fn fig1_closing_the_flower_inflates_the_petals_less_with_curvature() {
    let f = field("flower", &[]);
    let spec = example("examples/figures/fig1-flower-close.json");
    let (ours, base) = (edit(&f, spec, false), edit(&f, spec, true));
    let names = f.theta_names();
    let at = |n: &str| names.iter().position(|m| m == n).unwrap();
    let t0 = f.theta0();
    let d = |e: &EditResult, n: &str| e.theta[at(n)] - t0[at(n)];
    eprintln!("ours {:?}\nbase {:?}", ours.theta, base.theta);
    assert!(
        ours.report.constraints[0].residual < 1e-3 && base.report.constraints[0].residual < 1e-3
    );
    assert!(d(&ours, "opening") > d(&base, "opening") && d(&ours, "opening") > 0.1);
    assert!(
        d(&ours, "thickness") < 0.8 * d(&base, "thickness"),
        "inflation: ours {} baseline {}",
        d(&ours, "thickness"),
        d(&base, "thickness")
    );
}

/// Fig. 4 (examples/figures/fig4-emoji-upper-lip.json): the level-set term brings
/// the upper lip to the target but turns the lip's curve over; with the curvature
/// term the lip keeps its curve and the edit stops at a trade-off part of the way.
#[test]
fn fig4_the_upper_lip_keeps_its_curve_only_with_curvature() {
    let f = field("emoji", &[]);
    let spec = example("examples/figures/fig4-emoji-upper-lip.json");
    let (ours, base) = (edit(&f, spec, false), edit(&f, spec, true));
    let (o, b) = (&ours.report.constraints[0], &base.report.constraints[0]);
    let k0 = o.curvature_target[0];
    let start = base.report.energy_before.sqrt();
    assert!(b.residual < 1e-3, "{b:?}");
    assert!((b.curvature_after[0] - k0).abs() > 0.5 * k0.abs(), "{b:?}");
    assert!((o.curvature_after[0] - k0).abs() < 0.1 * k0.abs(), "{o:?}");
    assert!(
        o.residual < 0.6 * start,
        "no progress: {} of {start}",
        o.residual
    );
    // The parameters the trade-off holds on their bounds come as one note.
    let bounded: Vec<&String> = ours
        .report
        .notes
        .iter()
        .filter(|n| n.contains(" bound"))
        .collect();
    assert!(bounded.len() <= 1, "{bounded:#?}");
}

/// Fig. 2 (examples/figures/fig2-emoji-tilt-eyebrow.json): a pin with a tilt of 15°
/// on the eyebrow keeps the point on the outline and turns the outline's normal
/// there by 15°.
#[test]
fn fig2_a_tilt_pin_turns_the_eyebrow() {
    let f = field("emoji", &[]);
    let spec = example("examples/figures/fig2-emoji-tilt-eyebrow.json");
    let e = edit(&f, spec, false);
    let p = e.constraints[0].source.clone();
    let before = &probe(&f, &f.theta0(), std::slice::from_ref(&p))[0];
    let after = &probe(&f, &e.theta, std::slice::from_ref(&p))[0];
    let angle = |n: &[f64]| n[1].atan2(n[0]);
    let turned = (angle(&after.normal) - angle(&before.normal)).to_degrees();
    assert!((turned - 15.0).abs() < 1.0, "turned {turned}°");
    assert!(
        after.value.abs() < 1e-3,
        "left the outline: f = {}",
        after.value
    );
}

/// Fig. 5 (examples/figures/fig5-emoji-floating-eye.json, from a face half happy,
/// half laughing): opening the mouth can be done by the laughing face (the same
/// squinting eyes, a little farther apart) or the surprised one (wide mouth, open
/// eyes). Without the floating constraint the drag mixes in the surprised face and
/// the dome of material under the squinting eye's arch sinks and sharpens; with a
/// floating curvature constraint at the dome's top the eye keeps its shape and the
/// floating point follows the eye outward.
#[test]
fn fig5_a_floating_constraint_keeps_the_squinting_eye_as_the_mouth_opens() {
    let f = field("emoji", &[("happy", 0.5), ("laughing", 0.5)]);
    let text = example("examples/figures/fig5-emoji-floating-eye.json");
    let floating = edit(&f, text, false);
    let mut spec = EditSpec::from_json(text).unwrap();
    spec.constraints.truncate(1);
    let free = solve(&f, &spec, SolveOptions::default()).unwrap();
    // The dome's top: the highest point of the eye's lower outline (material below,
    // hole above) over the left eye, and the outline's curvature there.
    let dome = |theta: &[f64]| {
        let lower = |x: f64| {
            let (mut y0, mut y1) = (0.12, 0.12);
            while f.value(theta, &[x, y1]) < 0.0 {
                (y0, y1) = (y1, y1 + 0.002);
                assert!(y1 < 0.3, "no eye above ({x}, 0.12)");
            }
            for _ in 0..40 {
                let m = 0.5 * (y0 + y1);
                if f.value(theta, &[x, m]) < 0.0 {
                    y0 = m
                } else {
                    y1 = m
                }
            }
            y0
        };
        let (x, y) = (0..60)
            .map(|i| -0.35 + 0.002 * i as f64)
            .map(|x| (x, lower(x)))
            .fold((0.0, f64::MIN), |a, b| if b.1 > a.1 { b } else { a });
        (x, y, probe(&f, theta, &[vec![x, y]])[0].curvatures[0])
    };
    let (_, y0, k0) = dome(&f.theta0());
    let (_, y_float, k_float) = dome(&floating.theta);
    let (_, y_free, k_free) = dome(&free.theta);
    for (what, e) in [("floating", &floating), ("free", &free)] {
        assert!(
            e.report.constraints[0].residual < 1e-3,
            "{what}: {:?}",
            e.report.constraints[0]
        );
    }
    assert!(
        (y_float - y0).abs() < 0.004 && y0 - y_free > 0.01,
        "dome top {y0}: {y_float} floating, {y_free} free"
    );
    assert!(
        (k_float - k0).abs() < 0.1 * k0 && k_free - k0 > 0.15 * k0,
        "κ {k0}: {k_float} floating, {k_free} free"
    );
    let c = &floating.report.constraints[1];
    let moved_out = c.source[0] - c.final_position.as_ref().expect("floating position")[0];
    assert!(
        moved_out > 0.005,
        "the floating point moved {moved_out} outward"
    );
    assert!(
        (c.curvature_after[0] - c.curvature_target[0]).abs() < 1e-3 * k0,
        "{c:?}"
    );
}

/// Fig. 6 top (examples/figures/fig6-emoji-pinned-eyebrow.json): dragging the
/// lower lip down can be met by the surprised face (wide mouth, raised brows) or the
/// laughing one (the happy face's brows); the level-set drag alone mixes in the
/// surprised face, which lifts and thins the eyebrow. A pin (level set + curvature)
/// on the eyebrow's rounded inner end keeps the brow where and as it was, and the
/// mouth still opens.
#[test]
fn fig6_a_pin_holds_the_eyebrow_while_the_mouth_changes() {
    let f = field("emoji", &[]);
    let text = example("examples/figures/fig6-emoji-pinned-eyebrow.json");
    let pinned = edit(&f, text, false);
    let mut spec = EditSpec::from_json(text).unwrap();
    spec.constraints.truncate(1);
    let free = solve(&f, &spec, SolveOptions::default()).unwrap();
    let lip = pinned.constraints[0].source.clone();
    // The brow's end (pinned) and a point of its lower edge (not constrained).
    let (end, lower) = (pinned.constraints[1].source.clone(), vec![-0.28, 0.4217]);
    // How far the outline moved at a point: |f(θ, p)| / |∇f(θ, p)|.
    let moved = |theta: &[f64], p: &[f64]| {
        let d = &probe(&f, theta, &[p.to_vec()])[0];
        d.value.abs() / d.gradient_norm
    };
    let theta0 = f.theta0();
    assert!(
        moved(&theta0, &lower) < 1e-3,
        "the lower edge is not at {lower:?}"
    );
    for (what, e) in [("pinned", &pinned), ("free", &free)] {
        let m = moved(&e.theta, &lip);
        assert!(m > 0.06, "{what}: the lower lip moved only {m}");
        assert!(
            e.report.constraints[0].residual < 1e-3,
            "{what}: {:?}",
            e.report.constraints[0]
        );
    }
    for p in [&end, &lower] {
        let (pin, no_pin) = (moved(&pinned.theta, p), moved(&free.theta, p));
        assert!(
            pin < 1e-3 && no_pin > 0.01,
            "at {p:?}: {pin} pinned, {no_pin} free"
        );
    }
    // The brow's end keeps its roundness (κ = −1/half-thickness) only with the pin;
    // free, the point nearest to it on the thinned brow is twice as sharp.
    let on_surface = |theta: &[f64]| {
        let x = crate::constraint::project(&f, theta, &end, None, "the brow's end").unwrap();
        probe(&f, theta, &[x])[0].curvatures[0]
    };
    let (k0, k_pinned, k_free) = (
        on_surface(&theta0),
        on_surface(&pinned.theta),
        on_surface(&free.theta),
    );
    assert!(
        (k_pinned - k0).abs() < 0.01 * k0.abs(),
        "pinned: κ {k_pinned} vs {k0}"
    );
    assert!(
        (k_free - k0).abs() > 0.3 * k0.abs(),
        "free: κ {k_free} vs {k0}"
    );
}

/// Fig. 9b (examples/figures/fig9b-cup-floating-rim.json): dragging the cup's wall
/// outward can be met by a wider or a thicker wall (the wall is centred on
/// `radius`); the level-set term does some of both, while a floating curvature
/// constraint on the rim's half-round (curvature 1 / (wall/2 + rim)) keeps the
/// thickness and follows the rim outward.
#[test]
fn fig9b_a_floating_rim_constraint_keeps_the_cup_s_thickness() {
    let f = field("cup", &[]);
    let spec = example("examples/figures/fig9b-cup-floating-rim.json");
    let (ours, base) = (edit(&f, spec, false), edit(&f, spec, true));
    let (radius, wall) = (0, 1);
    let change = |e: &EditResult, i: usize| e.theta[i] - e.report.theta0[i];
    assert!(
        change(&base, wall) > 0.01,
        "baseline wall {}",
        change(&base, wall)
    );
    assert!(
        change(&ours, wall).abs() < 0.1 * change(&base, wall),
        "ours wall {} vs baseline {}",
        change(&ours, wall),
        change(&base, wall)
    );
    assert!(
        change(&ours, radius) > change(&base, radius),
        "ours widens more"
    );
    for e in [&ours, &base] {
        assert!(
            e.report.constraints[0].residual < 2e-3,
            "{:?}",
            e.report.constraints[0]
        );
    }
    let rim = &ours.report.constraints[1];
    assert!(rim.residual > 0.03, "the floating point stayed: {rim:?}");
    let k0 = rim.curvature_target[0];
    assert!((rim.curvature_after[0] - k0).abs() < 0.01 * k0, "{rim:?}");
}

/// Fig. 9c (examples/figures/fig9c-snowman-hat.json): dragging the side of the
/// hat's crown outward; the level-set term widens the hat, the curvature term keeps
/// the crown's radius (its curvature) and tilts the hat towards the drag instead,
/// and lowers the head, as the paper reports. (The paper's last step, the pin on the
/// neck, is the next test.)
#[test]
fn fig9c_the_curvature_term_tilts_the_hat_instead_of_widening_it() {
    let f = field("snowman", &[]);
    let spec = example("examples/figures/fig9c-snowman-hat.json");
    let (ours, base) = (edit(&f, spec, false), edit(&f, spec, true));
    let names = f.theta_names();
    let change = |e: &EditResult, name: &str| {
        let i = names.iter().position(|n| n == name).unwrap();
        e.theta[i] - e.report.theta0[i]
    };
    for e in [&ours, &base] {
        assert!(
            e.report.constraints[0].residual < 1e-3,
            "{:?}",
            e.report.constraints[0]
        );
    }
    assert!(
        change(&base, "hat_radius") > 0.02,
        "baseline {}",
        change(&base, "hat_radius")
    );
    assert!(
        change(&ours, "hat_radius").abs() < 0.005,
        "ours {}",
        change(&ours, "hat_radius")
    );
    // A negative tilt about z turns the crown's top towards +x, the drag's direction.
    assert!(
        change(&ours, "hat_tilt") < 3.0 * change(&base, "hat_tilt").min(-0.02),
        "tilt ours {} baseline {}",
        change(&ours, "hat_tilt"),
        change(&base, "hat_tilt")
    );
    assert!(
        change(&ours, "head_y") < -0.02,
        "head {}",
        change(&ours, "head_y")
    );
    let c = &ours.report.constraints[0];
    assert!((c.curvature_after[0] - c.curvature_target[0]).abs() < 0.01 * c.curvature_target[0]);
}

/// Fig. 9c, last step (examples/figures/fig9c-snowman-hat-pinned-neck.json): the
/// same drag with a pin on the neck keeps the head at its height (and size) while
/// the hat still tilts instead of widening. The body is frozen: this snowman's body
/// is not tied to its head (Fig. 9d), and with it free the pin is met by moving the
/// body down with the head. Without the pin, the same frozen edit lowers the head.
#[test]
fn fig9c_a_pin_on_the_neck_keeps_the_head_s_height() {
    let f = field("snowman", &[]);
    let text = example("examples/figures/fig9c-snowman-hat-pinned-neck.json");
    let pinned = edit(&f, text, false);
    let mut spec = EditSpec::from_json(text).unwrap();
    spec.constraints.truncate(1);
    let free = solve(&f, &spec, SolveOptions::default()).unwrap();
    let names = f.theta_names();
    let change = |e: &EditResult, name: &str| {
        let i = names.iter().position(|n| n == name).unwrap();
        e.theta[i] - e.report.theta0[i]
    };
    for c in &pinned.report.constraints {
        assert!(c.residual < 1e-3, "{c:?}");
    }
    for name in ["head_y", "head_radius", "hat_radius"] {
        assert!(
            change(&pinned, name).abs() < 0.002,
            "{name} {}",
            change(&pinned, name)
        );
    }
    assert!(
        change(&pinned, "hat_tilt") < -0.1,
        "tilt {}",
        change(&pinned, "hat_tilt")
    );
    assert!(
        change(&free, "head_y") < -0.02,
        "without the pin: head {}",
        change(&free, "head_y")
    );
}

/// Fig. 7 (examples/figures/fig7-house-tilt-bend.json): dragging a point of the
/// side wall down does not bend the house (the target is already on the wall; the
/// level-set term has nothing to ask of `bend`); adding a tilt of the wall's
/// normal at the target bends it.
#[test]
fn fig7_a_tilt_bends_the_house_where_a_drag_does_not() {
    let f = field("house", &[]);
    let spec = example("examples/figures/fig7-house-tilt-bend.json");
    let bend = f.theta_names().iter().position(|n| n == "bend").unwrap();
    let tilted = edit(&f, spec, false);
    let plain = edit(&f, spec, true);
    let t0 = f.theta0()[bend];
    eprintln!(
        "bend: tilt {} drag {}",
        tilted.theta[bend], plain.theta[bend]
    );
    assert!(
        tilted.theta[bend] - t0 > 0.05,
        "tilt: bend {}",
        tilted.theta[bend]
    );
    assert!(
        (plain.theta[bend] - t0).abs() < 0.02,
        "drag: bend {}",
        plain.theta[bend]
    );
    let c = &tilted.report.constraints[0];
    assert!(
        c.residual < 1e-3 && c.terms_after.tilt < 0.01 * c.terms_before.tilt,
        "{c:?}"
    );
}

/// A drag on the flower's axis (where the petals' polar repetition is not
/// differentiable) is refused with the constraint named, not run into NaN.
#[test]
fn a_point_without_second_derivatives_is_named() {
    let f = field("flower", &[]);
    let spec = EditSpec::from_json(
        r#"{"constraints": [{"kind": "pin", "point": [0.0, 0.2478, 0.0], "terms": {"curvature": 0.01}}]}"#,
    )
    .unwrap();
    let e = solve(&f, &spec, SolveOptions::default()).expect_err("an error");
    assert!(e.to_string().contains("constraints[0]"), "{e}");
}

// ---- Levenberg–Marquardt, continuation and the steerable solver ----

const CIRCLE_DRAG: &str = r#"{"constraints": [{"kind": "drag", "source": [0.0, 0.3], "target": [0.0, 0.42],
     "terms": {"orientation": 0.01, "curvature": 0.01}}], "freeze": ["cx", "cy"]}"#;

#[test]
fn lm_lands_a_circle_drag_in_a_few_iterations_per_increment() {
    let f = field("circle", &[("radius", 0.3)]);
    let e = edit(&f, CIRCLE_DRAG, false);
    assert_eq!(e.report.method, "lm");
    // 0.12 in increments of at most 0.005 (continuation auto).
    assert_eq!(e.report.steps, 24);
    assert!((e.theta[0] - 0.42).abs() < 1e-6, "radius {}", e.theta[0]);
    assert!(e.report.constraints[0].residual < 1e-6);
    // Each increment: about two damped steps and the iteration that sees E small.
    assert!(
        e.report.iterations <= 4 * e.report.steps,
        "{} iterations",
        e.report.iterations
    );
    // Continuation off: one increment, and LM still lands it on this easy problem.
    let one = edit(
        &f,
        &CIRCLE_DRAG.replace(
            r#""freeze""#,
            r#""solver": {"continuation": "off"}, "freeze""#,
        ),
        false,
    );
    assert_eq!(one.report.steps, 1);
    assert!(
        (one.theta[0] - 0.42).abs() < 1e-6,
        "radius {}",
        one.theta[0]
    );
}

#[test]
fn lm_keeps_parameters_in_their_ranges_and_frozen_ones_still() {
    // The circle's radius is at most 0.5: a drag to 0.6 ends on the bound with the
    // residual left, and the centre (frozen) does not move.
    let f = field("circle", &[("radius", 0.45)]);
    let e = edit(
        &f,
        r#"{"constraints": [{"kind": "drag", "source": [0.0, 0.45], "target": [0.0, 0.6]}],
           "freeze": ["cx", "cy"]}"#,
        false,
    );
    assert_eq!(e.theta[0], 0.5, "radius {}", e.theta[0]);
    assert_eq!(&e.theta[1..], &f.theta0()[1..]);
    assert!((e.report.constraints[0].residual - 0.1).abs() < 1e-6);
    assert!(e.theta.iter().all(|v| v.is_finite()));
}

#[test]
fn the_minimum_norm_step_leaves_unconstrained_directions_alone() {
    // One drag on a circle with every parameter free: the radius and the centre can
    // both move the point; the minimum-norm step moves each in proportion to how
    // much it moves the point (in range-scaled units), and nothing else.
    let f = field("circle", &[("radius", 0.3)]);
    let e = edit(
        &f,
        r#"{"constraints": [{"kind": "drag", "source": [0.3, 0.0], "target": [0.34, 0.0]}],
           "solver": {"continuation": "off"}}"#,
        false,
    );
    // cy does not move the point at (0.3, 0) along x: it stays.
    let cy = f.theta_names().iter().position(|n| n == "cy").unwrap();
    assert!(
        (e.theta[cy] - f.theta0()[cy]).abs() < 1e-9,
        "cy {}",
        e.theta[cy]
    );
    assert!(e.report.constraints[0].residual < 1e-7);
}

#[test]
fn a_steered_solver_retargets_from_where_it_is() {
    let f = field("circle", &[("radius", 0.3)]);
    let spec = EditSpec::from_json(CIRCLE_DRAG).unwrap();
    let mut s = Solver::from_spec(&f, &spec, Method::Full).unwrap();
    // Halfway first, as a mouse would pass it.
    s.retarget(&[vec![0.0, 0.36]]).unwrap();
    let mut n = 0;
    while !s.step().unwrap().done {
        n += 1;
        assert!(n < 500, "the solver does not finish");
    }
    assert!(
        (s.theta()[0] - 0.36).abs() < 1e-6,
        "radius {}",
        s.theta()[0]
    );
    s.retarget(&[vec![0.0, 0.42]]).unwrap();
    while !s.step().unwrap().done {}
    let e = s.finish();
    assert!((e.theta[0] - 0.42).abs() < 1e-6, "radius {}", e.theta[0]);
    assert_eq!(e.report.constraints[0].target, vec![0.0, 0.42]);
    // Bad targets are named.
    let mut s = Solver::from_spec(&f, &spec, Method::Full).unwrap();
    let err = s.retarget(&[vec![0.0]]).unwrap_err().to_string();
    assert!(err.contains("targets[0]"), "{err}");
    let err = s.retarget(&[]).unwrap_err().to_string();
    assert!(err.contains("1 constraints"), "{err}");
}

#[test]
fn lm_moves_floating_points_and_holds_pins() {
    // The ellipse's tip dragged out with a pin on its top: both residuals vanish.
    let f = field("ellipse", &[]);
    let m = builtin("ellipse").unwrap();
    let theta = m.defaults();
    let tip = first_crossing(&f, &theta, [1.0, 0.0], [-1.0, 0.0]);
    let top = first_crossing(&f, &theta, [0.0, 1.0], [0.0, -1.0]);
    let side = first_crossing(&f, &theta, [-1.0, 0.7], [0.8, -0.6]);
    let json = format!(
        r#"{{"constraints": [
             {{"kind": "drag", "source": [{}, {}], "target": [{}, {}]}},
             {{"kind": "pin", "point": [{}, {}]}},
             {{"kind": "floating", "point": [{}, {}], "terms": {{"curvature": 0.01}}}}]}}"#,
        tip[0],
        tip[1],
        tip[0] + 0.05,
        tip[1],
        top[0],
        top[1],
        side[0],
        side[1]
    );
    let e = edit(&f, &json, false);
    assert!(
        e.report.constraints[0].residual < 1e-5,
        "{:?}",
        e.report.constraints[0]
    );
    assert!(
        e.report.constraints[1].residual < 1e-5,
        "{:?}",
        e.report.constraints[1]
    );
    assert!(e.report.energy_after < 1e-3 * e.report.energy_before.max(1e-9) + 1e-8);
}

/// The first crossing of the 2D field's surface along a ray.
fn first_crossing(f: &ProceduralField, theta: &[f64], o: [f64; 2], d: [f64; 2]) -> Vec<f64> {
    let value = |x: &[f64]| f.value(theta, x);
    idrag_sdf::first_sign_change(&value, &o, &d, 0.0, 2.0, 0.001).expect("a crossing")
}

/// `examples/edits/circle-grow.json`: from its start (radius 0.35) a drag outward by
/// 0.1 grows the circle onto the target. From the circle's default radius, which is
/// its maximum, the same drag cannot land, and the report says which bound is in
/// the way.
#[test]
fn circle_grow_grows_the_circle_and_a_bound_in_the_way_is_named() {
    let spec = example("examples/edits/circle-grow.json");
    let start = EditSpec::from_json(spec).unwrap().start;
    assert!(
        matches!(&start, Some(Start::Params { params }) if params["radius"] == 0.35),
        "{start:?}"
    );
    let e = edit(&field("circle", &[("radius", 0.35)]), spec, false);
    assert!((e.theta[0] - 0.45).abs() < 1e-6, "radius {}", e.theta[0]);
    assert!(e.report.constraints[0].residual < 1e-6);
    assert!(e.report.notes.is_empty(), "{:?}", e.report.notes);
    let at_max = edit(
        &field("circle", &[]),
        r#"{"constraints": [{"kind": "drag", "source": [0.5, 0.0], "target": [0.6, 0.0]}],
           "freeze": ["cx", "cy"]}"#,
        false,
    );
    assert!(at_max.report.constraints[0].residual > 0.05);
    let said = at_max.report.notes.join("\n");
    assert!(
        said.contains("`radius` ends on its upper bound 0.5"),
        "{said}"
    );
}

/// `examples/edits/ellipse-tip.json`: raising the ellipse's tip with a floating
/// curvature point on its top. The baseline lands the tip and bends the top
/// (κ 1.235 → 1.251); ours moves the ellipse up further and keeps the top's
/// curvature.
#[test]
fn ellipse_tip_moves_the_ellipse_up_and_keeps_the_top_s_curvature() {
    let f = field("ellipse", &[]);
    let spec = example("examples/edits/ellipse-tip.json");
    let (ours, base) = (edit(&f, spec, false), edit(&f, spec, true));
    let cy = f.theta_names().iter().position(|n| n == "cy").unwrap();
    for e in [&ours, &base] {
        assert!(e.report.constraints[0].residual < 1e-6, "{:?}", e.report);
    }
    assert!(
        ours.theta[cy] > base.theta[cy] + 0.02,
        "cy: ours {}, baseline {}",
        ours.theta[cy],
        base.theta[cy]
    );
    let change = |e: &EditResult| {
        let c = &e.report.constraints[1];
        (c.curvature_after[0] - c.curvature_before[0]).abs()
    };
    assert!(change(&ours) < 1e-4, "ours changed κ by {}", change(&ours));
    assert!(
        change(&base) > 0.01,
        "the baseline changed κ by {}",
        change(&base)
    );
}

/// `examples/edits/issue-example.json`: every constraint kind at once on a circle
/// whose radius is frozen, so only its centre can answer: it moves toward the
/// drag's target, the floating point keeps its curvature with our terms, and the
/// constraints pull against each other (the drag lands within 1e-2).
#[test]
fn issue_example_moves_the_circle_and_balances_its_constraints() {
    let f = field("circle", &[]);
    let spec = example("examples/edits/issue-example.json");
    let (ours, base) = (edit(&f, spec, false), edit(&f, spec, true));
    for e in [&ours, &base] {
        assert_eq!(e.theta[0], 0.5, "the radius is frozen");
        assert!(e.theta[1] > 0.09 && e.theta[1] < 0.12, "cx {}", e.theta[1]);
    }
    assert!(ours.report.constraints[0].residual < 1e-2);
    let floating = &ours.report.constraints[2];
    assert!(
        (floating.curvature_after[0] - floating.curvature_before[0]).abs() < 1e-4,
        "{floating:?}"
    );
}

/// Issue 38, item 9: with every parameter frozen nothing can move, with or without
/// a floating point (which ran 242 iterations and reported `Converged`); both are
/// refused the same way, by `check` as by `solve`.
#[test]
fn an_edit_that_cannot_move_is_refused_with_or_without_a_floating_point() {
    let f = field("circle", &[("radius", 0.3)]);
    let drag = r#"{"kind": "drag", "source": [0.3, 0.0], "target": [0.35, 0.0]}"#;
    let floating = r#"{"kind": "floating", "point": [0.0, 0.3], "terms": {"curvature": 0.01}}"#;
    let mut messages = Vec::new();
    for constraints in [drag.to_string(), format!("{drag}, {floating}")] {
        let spec = EditSpec::from_json(&format!(
            r#"{{"constraints": [{constraints}], "freeze": ["radius", "cx", "cy"]}}"#
        ))
        .unwrap();
        let solved = solve(&f, &spec, SolveOptions::default())
            .unwrap_err()
            .to_string();
        let checked = check(&f, &spec).unwrap_err().to_string();
        assert_eq!(solved, checked);
        assert!(solved.contains("freezes every parameter"), "{solved}");
        messages.push(solved);
    }
    assert_eq!(messages[0], messages[1]);
}

/// Issue 38, item 10: constraints that cannot all hold end in a least-squares
/// compromise, and the report says which stay off and by how much.
#[test]
fn contradicting_constraints_are_noted_with_how_far_each_stays_off() {
    let f = field("circle", &[("radius", 0.3)]);
    let solved = |constraints: &str| {
        let spec = format!(r#"{{"constraints": [{constraints}], "freeze": ["cx", "cy"]}}"#);
        edit(&f, &spec, false)
    };
    let off = |e: &EditResult| {
        e.report
            .notes
            .iter()
            .find(|n| n.contains("the solve found no shape"))
            .cloned()
            .unwrap_or_default()
    };
    // One source to two targets: the radius settles between them.
    let e = solved(
        r#"{"kind": "drag", "source": [0.3, 0.0], "target": [0.36, 0.0]},
           {"kind": "drag", "source": [0.3, 0.0], "target": [0.4, 0.0]}"#,
    );
    let note = off(&e);
    assert!(note.starts_with("2 of 2 constraints"), "{note}");
    for (i, c) in e.report.constraints.iter().enumerate() {
        assert!(c.residual > 0.01, "{c:?}");
        assert!(
            note.contains(&format!("constraints[{i}] (drag) by {:.2e}", c.residual)),
            "{note}"
        );
    }
    // A drag and a pin at one point.
    let e = solved(
        r#"{"kind": "drag", "source": [0.3, 0.0], "target": [0.36, 0.0]},
           {"kind": "pin", "point": [0.3, 0.0]}"#,
    );
    let note = off(&e);
    assert!(note.contains("(drag)") && note.contains("(pin)"), "{note}");
    // One drag against 255 pins: the note lists the worst and counts the rest.
    let pins: Vec<String> = (0..255)
        .map(|k| {
            let a = 0.3 + 5.5 * k as f64 / 255.0;
            format!(
                r#"{{"kind": "pin", "point": [{}, {}]}}"#,
                0.3 * a.cos(),
                0.3 * a.sin()
            )
        })
        .collect();
    let e = solved(&format!(
        r#"{{"kind": "drag", "source": [0.3, 0.0], "target": [0.36, 0.0]}}, {}"#,
        pins.join(", ")
    ));
    let note = off(&e);
    assert!(
        note.contains("of 256 constraints") && note.contains("more"),
        "{note}"
    );
    // One drag beyond the model's range (the radius at its maximum 0.5).
    let at_max = edit(
        &field("circle", &[]),
        r#"{"constraints": [{"kind": "drag", "source": [0.5, 0.0], "target": [0.6, 0.0]}],
           "freeze": ["cx", "cy"]}"#,
        false,
    );
    let note = off(&at_max);
    assert!(
        note.starts_with("constraints[0] (drag) by") && note.contains("ends off the surface"),
        "{note}"
    );
    // Constraints that agree leave no such note.
    let e = solved(r#"{"kind": "drag", "source": [0.3, 0.0], "target": [0.36, 0.0]}"#);
    assert!(off(&e).is_empty(), "{:?}", e.report.notes);
}

/// Issue 38, item 8: a decoder knows shapes only in `[-1, 1]^dim`; a target (or a
/// retarget) outside is refused by name instead of claiming a converged edit.
#[test]
fn a_decoder_refuses_targets_outside_its_domain() {
    let cfg = idrag_model::DecoderConfig::new(2)
        .with_hidden(16)
        .with_layers(2)
        .with_latent(4);
    let f = NeuralField::new(
        cfg.init(&burn::tensor::Device::flex(), 3).to_plain(),
        vec![0.2, -0.1, 0.3, 0.05],
    );
    let p = surface_point(&f, 0.1);
    for target in ["[0.1, 3.0]", "[1e6, 0.0]", "[-1.01, 0.0]"] {
        let spec = EditSpec::from_json(&format!(
            r#"{{"constraints": [{{"kind": "drag", "source": {p:?}, "target": {target}}}]}}"#
        ))
        .unwrap();
        let e = check(&f, &spec).unwrap_err().to_string();
        assert!(
            e.contains("constraints[0].target") && e.contains("outside the model's domain"),
            "{target}: {e}"
        );
    }
    // The same for a live drag's new target.
    let spec = EditSpec::from_json(&format!(
        r#"{{"constraints": [{{"kind": "drag", "source": {p:?}, "target": {p:?}}}]}}"#
    ))
    .unwrap();
    let mut solver = Solver::from_spec(&f, &spec, Method::Full).unwrap();
    let e = solver.retarget(&[vec![p[0], 2.0]]).unwrap_err().to_string();
    assert!(e.contains("targets[0]") && e.contains("domain"), "{e}");
}

/// The latent prior `w Σ ((z − c) / σ)²`: added to the energy as the report shows it
/// (checked by hand at the start), it holds the code closer the larger its weight,
/// the baseline goes without it, and it is refused where there are no training codes.
#[test]
fn the_latent_prior_holds_the_code_and_adds_its_energy() {
    let cfg = idrag_model::DecoderConfig::new(2)
        .with_hidden(32)
        .with_layers(2)
        .with_latent(4);
    let mut f = NeuralField::new(
        cfg.init(&burn::tensor::Device::flex(), 3).to_plain(),
        vec![0.2, -0.1, 0.3, 0.05],
    );
    let codes: Vec<Vec<f64>> = (0..6)
        .map(|i| {
            let t = i as f64;
            vec![
                0.2 + 0.1 * t.sin(),
                -0.1 + 0.05 * t.cos(),
                0.3 + 0.2 * (2.0 * t).sin(),
                0.02 * t,
            ]
        })
        .collect();
    f.spread = idrag_field::CodeSpread::of(&codes);
    let spread = f.spread.clone().unwrap();
    let p = surface_point(&f, 0.1);
    let spec = |prior: &str| {
        format!(
            r#"{{"constraints": [{{"kind": "drag", "source": {p:?}, "target": [{}, {}]}}]{prior}}}"#,
            p[0] + 0.05,
            p[1]
        )
    };
    let plain = edit(&f, &spec(""), false);
    // Measured from the start: the larger the weight, the shorter the code's move.
    let moved = |e: &EditResult| -> f64 {
        e.theta
            .iter()
            .zip(&f.code)
            .zip(&spread.std)
            .map(|((z, z0), s)| ((z - z0) / s).powi(2))
            .sum()
    };
    let mut from_start = vec![moved(&plain)];
    for w in [1e-3, 1e-1] {
        let e = edit(
            &f,
            &spec(&format!(r#", "latent_prior": {{"weight": {w}}}"#)),
            false,
        );
        // Centred at the start, the prior adds nothing there.
        assert!((e.report.energy_before - plain.report.energy_before).abs() < 1e-12);
        from_start.push(moved(&e));
    }
    assert!(
        from_start[2] < from_start[1] && from_start[1] < from_start[0],
        "{from_start:?}"
    );
    // Centred at the training mean: at the start it adds w Σ ((z₀ − μ) / σ)².
    let w = 0.01;
    let mean = edit(
        &f,
        &spec(&format!(
            r#", "latent_prior": {{"weight": {w}, "centre": "mean"}}"#
        )),
        false,
    );
    let by_hand: f64 = f
        .code
        .iter()
        .zip(spread.mean.iter().zip(&spread.std))
        .map(|(z, (m, s))| w * ((z - m) / s).powi(2))
        .sum();
    let added = mean.report.energy_before - plain.report.energy_before;
    assert!(
        (added - by_hand).abs() < 1e-9 * by_hand.max(1.0),
        "{added} vs {by_hand}"
    );
    // The baseline is the level set alone.
    let base = edit(
        &f,
        &spec(r#", "latent_prior": {"weight": 0.01, "centre": "mean"}"#),
        true,
    );
    let plain_base = edit(&f, &spec(""), true);
    assert_eq!(base.theta, plain_base.theta);
    // Refused: a weight that is not a number ≥ 0, and a model without training codes.
    let bad = EditSpec::from_json(&spec(r#", "latent_prior": {"weight": -1}"#)).unwrap();
    assert!(
        check(&f, &bad)
            .unwrap_err()
            .to_string()
            .contains("latent_prior")
    );
    let circle = field("circle", &[("radius", 0.3)]);
    let spec = EditSpec::from_json(
        r#"{"constraints": [{"kind": "drag", "source": [0.3, 0.0], "target": [0.35, 0.0]}],
            "latent_prior": {"weight": 0.01}}"#,
    )
    .unwrap();
    let e = check(&circle, &spec).unwrap_err().to_string();
    assert!(
        e.contains("latent_prior") && e.contains("training codes"),
        "{e}"
    );
}

/// The codes metric: LM's first damped step is the least change of the code in
/// `G = (Σ + ρI)⁻¹` that meets the linearised drag, `Δz = −S j r / (jᵀ S j + λ₀)` with
/// `S = Σ + ρI`, `j = ∂f/∂z` at the target (by central differences here) and `λ₀` the
/// first damping; the latent metric's is the same with `S = I`. With correlated
/// training codes the two differ, and each is the shorter in its own metric.
#[test]
fn the_codes_metric_step_is_the_least_change_in_the_codes_covariance() {
    let cfg = idrag_model::DecoderConfig::new(2)
        .with_hidden(32)
        .with_layers(2)
        .with_latent(4);
    let z0 = vec![0.2, -0.1, 0.3, 0.05];
    let mut f = NeuralField::new(
        cfg.init(&burn::tensor::Device::flex(), 3).to_plain(),
        z0.clone(),
    );
    // Codes along one slanted line, with a little spread off it.
    let codes: Vec<Vec<f64>> = (0..8)
        .map(|i| {
            let t = i as f64 / 7.0 - 0.5;
            let e = 0.02 * (3.0 * i as f64).sin();
            vec![0.2 + t, -0.1 + 0.8 * t + e, 0.3 - 0.5 * t, 0.05 + e]
        })
        .collect();
    f.spread = idrag_field::CodeSpread::of(&codes);
    let spread = f.spread.clone().unwrap();
    let p = surface_point(&f, 0.1);
    let q = [p[0] + 0.02, p[1]];
    let step = |metric: &str| {
        let e = edit(
            &f,
            &format!(
                r#"{{"constraints": [{{"kind": "drag", "source": {p:?}, "target": {q:?}}}],
                    "solver": {{"iterations": 1, "continuation": "off", "precision": "f64", "metric": {metric}}}}}"#
            ),
            true,
        );
        e.theta
            .iter()
            .zip(&z0)
            .map(|(a, b)| a - b)
            .collect::<Vec<f64>>()
    };
    let r = f.value(&z0, &q);
    let h = 1e-6;
    let j: Vec<f64> = (0..4)
        .map(|k| {
            let mut a = z0.clone();
            let mut b = z0.clone();
            a[k] += h;
            b[k] -= h;
            (f.value(&a, &q) - f.value(&b, &q)) / (2.0 * h)
        })
        .collect();
    let lambda0 = 1e-3;
    let least = |s: &dyn Fn(usize, usize) -> f64| -> Vec<f64> {
        let sj: Vec<f64> = (0..4)
            .map(|a| (0..4).map(|b| s(a, b) * j[b]).sum())
            .collect();
        let jsj: f64 = (0..4).map(|a| j[a] * sj[a]).sum();
        sj.iter().map(|v| -v * r / (jsj + lambda0)).collect()
    };
    let identity = |a: usize, b: usize| if a == b { 1.0 } else { 0.0 };
    let covariance =
        |a: usize, b: usize| spread.covariance[a * 4 + b] + CODES_RIDGE * identity(a, b);
    let close = |got: &[f64], want: &[f64], what: &str| {
        let scale = want.iter().map(|v| v.abs()).fold(0.0, f64::max);
        for (g, w) in got.iter().zip(want) {
            assert!(
                (g - w).abs() <= 1e-5 * scale,
                "{what}: {got:?} against {want:?}"
            );
        }
    };
    let (latent, codes_step) = (step(r#""latent""#), step(r#""codes""#));
    close(&latent, &least(&identity), "latent");
    close(&codes_step, &least(&covariance), "codes");
    // Each is the shorter in its own metric (G-norm: Δzᵀ S⁻¹ Δz, by solving S y = Δz).
    let g_norm = |dz: &[f64]| {
        let mut a: Vec<f64> = (0..16).map(|at| covariance(at / 4, at % 4)).collect();
        let y = idrag_model::dense::cholesky_solve(&mut a, 4, dz.to_vec()).unwrap();
        dz.iter().zip(&y).map(|(d, y)| d * y).sum::<f64>()
    };
    let euclid = |dz: &[f64]| dz.iter().map(|d| d * d).sum::<f64>();
    assert!(euclid(&latent) < euclid(&codes_step) && g_norm(&codes_step) < g_norm(&latent));
    // A blend, `{"latent": 1, "codes": 3}`: G = (I + 3 Ĝ)/4 + 10⁻⁶ I with Ĝ the codes
    // metric scaled to a mean diagonal of 1; its step is `S = G⁻¹`'s.
    let inverse = |m: &dyn Fn(usize, usize) -> f64| -> Vec<f64> {
        let mut inv = vec![0.0; 16];
        for c in 0..4 {
            let mut a: Vec<f64> = (0..16).map(|at| m(at / 4, at % 4)).collect();
            let unit = (0..4).map(|k| identity(k, c)).collect();
            let col = idrag_model::dense::cholesky_solve(&mut a, 4, unit).unwrap();
            for (k, v) in col.into_iter().enumerate() {
                inv[k * 4 + c] = v;
            }
        }
        inv
    };
    let codes_g = inverse(&covariance);
    let mean_diagonal = (0..4).map(|k| codes_g[k * 5]).sum::<f64>() / 4.0;
    let blend_g = |a: usize, b: usize| {
        (identity(a, b) + 3.0 * codes_g[a * 4 + b] / mean_diagonal) / 4.0 + 1e-6 * identity(a, b)
    };
    let blend_s = inverse(&blend_g);
    let blend = step(r#"{"latent": 1, "codes": 3}"#);
    close(&blend, &least(&|a, b| blend_s[a * 4 + b]), "latent + codes");
    // A latent prior under the codes metric is measured in it: centred at the
    // training mean, it adds w (z₀ − μ)ᵀ (v̄ (Σ + ρI))⁻¹ (z₀ − μ) at the start.
    let energy_before = |prior: &str| {
        edit(
            &f,
            &format!(
                r#"{{"constraints": [{{"kind": "drag", "source": {p:?}, "target": {q:?}}}],
                    "solver": {{"iterations": 1, "precision": "f64", "metric": "codes"}}{prior}}}"#
            ),
            false,
        )
        .report
        .energy_before
    };
    let w = 0.01;
    let added = energy_before(&format!(
        r#", "latent_prior": {{"weight": {w}, "centre": "mean"}}"#
    )) - energy_before("");
    let off: Vec<f64> = z0.iter().zip(&spread.mean).map(|(z, m)| z - m).collect();
    let mut a: Vec<f64> = (0..16)
        .map(|at| spread.mean_variance * covariance(at / 4, at % 4))
        .collect();
    let y = idrag_model::dense::cholesky_solve(&mut a, 4, off.clone()).unwrap();
    let want = w * off.iter().zip(&y).map(|(o, y)| o * y).sum::<f64>();
    assert!(
        (added - want).abs() <= 1e-9 * want.abs(),
        "{added} against {want}"
    );
    // The codes metric with the codes' spread as units is refused (both set the units).
    let e = EditSpec::from_json(&format!(
        r#"{{"constraints": [{{"kind": "drag", "source": {p:?}, "target": {q:?}}}], "solver": {{"metric": "codes", "latent_scale": "spread"}}}}"#
    ))
    .map(|s| solve(&f, &s, SolveOptions::default()).map(|_| ()))
    .unwrap()
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("solver.latent_scale") && e.contains("metric"),
        "{e}"
    );
}

/// `solver.metric` is a name or a blend of weights; a blend writes back as it was
/// read, the command line's `codes=0.7,surface=0.3` is the same blend, and a blend
/// with a negative, non-finite or all-zero weight, or an unknown name, is refused
/// naming what it got.
#[test]
fn a_step_metric_is_a_name_or_a_blend_of_weights() {
    let metric = |text: &str| {
        EditSpec::from_json(&format!(
            r#"{{"constraints": [{{"kind": "pin", "point": [0.5, 0.0]}}], "solver": {{"metric": {text}}}}}"#
        ))
        .map(|s| s.solver.metric.unwrap())
        .map_err(|e| e.to_string())
    };
    assert_eq!(metric(r#""surface""#).unwrap(), StepMetric::SURFACE);
    assert_eq!(metric(r#"{"codes": 1}"#).unwrap(), StepMetric::CODES);
    let blend = metric(r#"{"codes": 0.7, "surface": 0.3}"#).unwrap();
    assert_eq!((blend.latent, blend.codes, blend.surface), (0.0, 0.7, 0.3));
    assert_eq!(blend.name(), "codes=0.7,surface=0.3");
    assert_eq!(
        "codes=0.7,surface=0.3".parse::<StepMetric>().unwrap(),
        blend
    );
    assert_eq!(
        serde_json::to_value(blend).unwrap(),
        serde_json::json!({"codes": 0.7, "surface": 0.3})
    );
    assert_eq!(serde_json::to_value(StepMetric::CODES).unwrap(), "codes");
    for bad in [
        r#"{"codes": -1, "surface": 1}"#,
        r#"{"codes": 0}"#,
        r#"{"latent": "x"}"#,
        r#"{"codez": 1}"#,
        r#""euclid""#,
    ] {
        let e = metric(bad).unwrap_err();
        assert!(e.contains("metric") || e.contains("weights"), "{bad}: {e}");
    }
    assert!(
        "codes=x"
            .parse::<StepMetric>()
            .unwrap_err()
            .contains("codes=x")
    );
}
