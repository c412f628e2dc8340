//! Issue 17: the paper's Fig. 10 on the shipped decoders. Each example of
//! `examples/figures/fig10*.json` is run with the baseline and the full method, and
//! what the paper claims is measured on the decoded surfaces with `idrag probe`.

use super::*;

type P3 = [f64; 3];

/// What `idrag probe --json` says of one point.
struct Probed {
    value: f64,
    gradient: P3,
    /// Principal curvatures, the larger first.
    curvatures: [f64; 2],
}

/// The field of a checkpoint (`which`: `--shape I` or `--latent FILE`) at points.
fn probe(run: &str, which: &[&str], pts: &[P3]) -> Vec<Probed> {
    let texts: Vec<String> = pts
        .iter()
        .map(|p| format!("{},{},{}", p[0], p[1], p[2]))
        .collect();
    let mut args = vec!["probe", "--model", run, "--json"];
    for p in &texts {
        args.extend(["--point", p.as_str()]);
    }
    args.extend_from_slice(which);
    let v = json(&ok(&args));
    let f = |x: &serde_json::Value| x.as_f64().unwrap();
    v["points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| Probed {
            value: f(&p["value"]),
            gradient: [0, 1, 2].map(|k| f(&p["gradient"][k])),
            curvatures: [0, 1].map(|k| f(&p["curvatures"][k])),
        })
        .collect()
}

/// The zero crossings of the field on the segment `a`–`b` sampled at `n + 1` points,
/// each linearly interpolated between its two samples.
fn crossings(run: &str, which: &[&str], a: P3, b: P3, n: usize) -> Vec<P3> {
    let at = |t: f64| [0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * t);
    let ts: Vec<f64> = (0..=n).map(|i| i as f64 / n as f64).collect();
    let pts: Vec<P3> = ts.iter().map(|&t| at(t)).collect();
    let v = probe(run, which, &pts);
    (1..=n)
        .filter(|&i| (v[i - 1].value > 0.0) != (v[i].value > 0.0))
        .map(|i| {
            let (f0, f1) = (v[i - 1].value, v[i].value);
            at(ts[i - 1] + (ts[i] - ts[i - 1]) * f0 / (f0 - f1))
        })
        .collect()
}

fn dist(a: P3, b: P3) -> f64 {
    (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt()
}

/// Runs `spec` on shape 0 of `run` with the full method and the baseline (small
/// images: the measures below probe the fields), checks that both end with the first
/// constraint's |f| at most `reach`, and returns the two result files (ours, baseline).
fn edit_both(run: &str, spec: &str, out: &Path, reach: f64) -> [PathBuf; 2] {
    ["ours", "baseline"].map(|name| {
        let dir = out.join(name);
        let mut args = vec![
            "edit",
            "--model",
            run,
            "--shape",
            "0",
            "--spec",
            spec,
            "--out",
            s(&dir),
            "--size",
            "64",
            "--resolution",
            "32",
        ];
        if name == "baseline" {
            args.push("--baseline");
        }
        ok(&args);
        let r = json(&std::fs::read_to_string(dir.join("report.json")).unwrap());
        let c = &r["constraints"][0];
        assert!(c["residual"].as_f64().unwrap() < reach, "{name}: {c}");
        dir.join("result.json")
    })
}

/// The `idrag probe` arguments of the three states of an edit of shape 0: before,
/// ours (its result file) and the baseline's.
fn states<'a>(ours: &'a Path, base: &'a Path) -> [[&'a str; 2]; 3] {
    [
        ["--shape", "0"],
        ["--latent", s(ours)],
        ["--latent", s(base)],
    ]
}

/// The unit normal of a checkpoint's field at a point.
fn normal(run: &str, which: &[&str], p: P3) -> P3 {
    let g = probe(run, which, &[p])[0].gradient;
    let n = dist(g, [0.0; 3]);
    g.map(|x| x / n)
}

/// Fig. 10b (fig10b-vase-tilt-rim): on the shipped vase decoder a pin with a 15° tilt
/// below the rim turns the surface's normal there by 15° while the point stays on the
/// surface. The level-set pin alone starts at zero energy, so Levenberg–Marquardt
/// takes no step and the normal stays (0.00°; Adam's drift in the latent turned it
/// by 0.96° on the 160-vase decoder). The README and `idrag examples` quote both.
#[test]
fn fig10b_a_tilt_pin_turns_the_vase_s_normal_by_the_requested_angle() {
    let out = tmp("fig10b");
    let run = "checkpoints/vases";
    let results = edit_both(
        run,
        "examples/figures/fig10b-vase-tilt-rim.json",
        &out,
        1e-4,
    );
    let r = json(&std::fs::read_to_string(out.join("ours/report.json")).unwrap());
    let p = [0, 1, 2].map(|k| r["constraints"][0]["source"][k].as_f64().unwrap());
    let n0 = normal(run, &["--shape", "0"], p);
    let angles = results.map(|file| {
        let n1 = normal(run, &["--latent", s(&file)], p);
        let cos: f64 = (0..3).map(|k| n0[k] * n1[k]).sum();
        cos.clamp(-1.0, 1.0).acos().to_degrees()
    });
    eprintln!("fig10b: ours {:.2}°, baseline {:.2}°", angles[0], angles[1]);
    assert!(
        (angles[0] - 15.0).abs() <= 2.0,
        "ours turned the normal by {}°",
        angles[0]
    );
    assert!(angles[1] < 0.5, "the baseline turned it by {}°", angles[1]);
}

/// The table leg in the (+x, +z) quadrant of a table decoder at height `y`: its width
/// along the diagonal x = z (between the last two crossings of the ray out from the
/// table's axis), and the outer surface point.
fn leg_at(run: &str, which: &[&str], y: f64) -> (Option<f64>, Option<P3>) {
    let c = crossings(run, which, [0.3, y, 0.3], [0.6, y, 0.6], 300);
    let outer = c.last().copied();
    let width = (c.len() >= 2).then(|| dist(c[c.len() - 2], c[c.len() - 1]));
    (width, outer)
}

/// The larger principal curvature along a vertical line of outer surface points of
/// the leg, from its foot (y = −0.40) up to y = −0.10 in steps of 0.02; `None` where
/// the leg no longer reaches.
fn leg_profile(run: &str, which: &[&str]) -> Vec<Option<f64>> {
    let points: Vec<Option<P3>> = (0..=15)
        .map(|j| leg_at(run, which, -0.40 + 0.02 * j as f64).1)
        .collect();
    let found: Vec<P3> = points.iter().flatten().copied().collect();
    let mut k = probe(run, which, &found).into_iter();
    points
        .iter()
        .map(|p| p.map(|_| k.next().unwrap().curvatures[0]))
        .collect()
}

/// Fig. 10c (fig10c-table-foot-widen): dragging a point on a leg's foot outward. With
/// the (relative) curvature term the leg thickens and the foot widens while the
/// curvature profile along the leg stays as it was; the level-set term alone reaches
/// the target by splaying the legs, and the foot gets narrower and shorter: its
/// profile is not kept. (The paper's baseline widens the foot with a kink in its
/// profile; ours breaks the profile differently, the claim about our method holds.)
#[test]
fn fig10c_the_curvature_term_widens_the_table_s_foot_and_keeps_its_profile() {
    let out = tmp("fig10c");
    let run = "checkpoints/tables";
    let [ours, base] = edit_both(
        run,
        "examples/figures/fig10c-table-foot-widen.json",
        &out,
        1e-4,
    );
    let [before, ours, base] = states(&ours, &base);
    let width = |which: &[&str], y| leg_at(run, which, y).0.expect("the leg is there");
    for y in [-0.38, -0.34] {
        let (w0, w1) = (width(&before, y), width(&ours, y));
        eprintln!("fig10c: leg width at y = {y}: {w0:.4} before, {w1:.4} ours");
        assert!(
            w1 >= w0 + 0.01,
            "ours: the foot at y = {y} went {w0} -> {w1}"
        );
    }
    let (w0, wb) = (width(&before, -0.38), width(&base, -0.38));
    eprintln!("fig10c: foot width at y = -0.38: {w0:.4} before, {wb:.4} baseline");
    assert!(wb <= w0 - 0.01, "the baseline's foot went {w0} -> {wb}");

    let k0 = leg_profile(run, &before);
    let change = |k: &[Option<f64>]| {
        k0.iter()
            .zip(k)
            .filter_map(|(a, b)| Some((a.as_ref()? - b.as_ref()?).abs()))
            .fold(0.0, f64::max)
    };
    let (ko, kb) = (leg_profile(run, &ours), leg_profile(run, &base));
    eprintln!(
        "fig10c: max |Δκ₁| along the leg: ours {:.2}, baseline {:.2}",
        change(&ko),
        change(&kb)
    );
    assert!(k0.iter().chain(&ko).all(Option::is_some), "{k0:?} {ko:?}");
    assert!(change(&ko) <= 2.0, "ours: {k0:?} -> {ko:?}");
    assert!(change(&kb) > change(&ko), "baseline: {k0:?} -> {kb:?}");
    assert!(
        kb[0].is_none(),
        "the baseline's foot still reaches y = -0.40"
    );
}

/// The table top's thickness on the vertical line through its centre, and the mean
/// larger principal curvature of its edge at mid-thickness on the four sides.
fn table_top(run: &str, which: &[&str]) -> (f64, f64) {
    let c = crossings(run, which, [0.0, 0.2, 0.0], [0.0, 0.5, 0.0], 300);
    let (bottom, top) = (c[0], c[c.len() - 1]);
    let y = 0.5 * (bottom[1] + top[1]);
    let edge: Vec<P3> = [[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]
        .iter()
        .map(|[dx, dz]| {
            let c = crossings(
                run,
                which,
                [0.3 * dx, y, 0.3 * dz],
                [0.5 * dx, y, 0.5 * dz],
                200,
            );
            *c.last().expect("the top's edge")
        })
        .collect();
    let k = probe(run, which, &edge);
    let mean = k.iter().map(|p| p.curvatures[0]).sum::<f64>() / k.len() as f64;
    (top[1] - bottom[1], mean)
}

/// Fig. 10d (fig10d-table-raise-floating-edge): dragging the centre of the table top
/// up. The level-set term alone thickens the top and flattens the rounding of its
/// edge (the top becomes a slab); a floating relative-curvature constraint on the
/// edge keeps the thickness and the edge's rounding closer to the original.
#[test]
fn fig10d_a_floating_constraint_keeps_the_table_top_s_thickness_and_rounding() {
    let out = tmp("fig10d");
    let run = "checkpoints/tables";
    let spec = "examples/figures/fig10d-table-raise-floating-edge.json";
    let [ours, base] = edit_both(run, spec, &out, 1e-4);
    let [(t0, k0), (to, ko), (tb, kb)] = states(&ours, &base).map(|w| table_top(run, &w));
    eprintln!(
        "fig10d: thickness {t0:.4} / baseline {tb:.4} / ours {to:.4}; edge κ₁ {k0:.1} / {kb:.1} / {ko:.1}"
    );
    assert!(tb - t0 > 0.008, "the baseline does not thicken the top");
    assert!(
        (to - t0).abs() <= 0.75 * (tb - t0),
        "thickness: ours {to}, baseline {tb}, before {t0}"
    );
    assert!(
        (ko - k0).abs() <= 0.75 * (kb - k0).abs(),
        "edge curvature: ours {ko}, baseline {kb}, before {k0}"
    );
}

/// Fig. 10a (fig10a-vase-concave-rim): a pin below the vase's rim with a target
/// curvature of the other sign turns the point from convex to concave: the larger
/// principal curvature changes sign (both end negative) while the point stays on the
/// surface; the level-set pin alone keeps it convex. What the test cannot see and the
/// example says: the decoded wall below the rim tears (the 160 training vases have no
/// concave top for the latent to move to).
#[test]
fn fig10a_a_negative_curvature_target_turns_the_vase_s_rim_concave() {
    let out = tmp("fig10a");
    let run = "checkpoints/vases";
    let spec = "examples/figures/fig10a-vase-concave-rim.json";
    let [ours, base] = edit_both(run, spec, &out, 2e-3);
    let r = json(&std::fs::read_to_string(out.join("ours/report.json")).unwrap());
    let c = &r["constraints"][0];
    let p = [0, 1, 2].map(|k| c["source"][k].as_f64().unwrap());
    let [k0, ko, kb] = states(&ours, &base).map(|w| probe(run, &w, &[p])[0].curvatures);
    eprintln!("fig10a: κ before {k0:?}, ours {ko:?}, baseline {kb:?}");
    assert!(k0[0] > 1.0, "the rim is not convex before: {k0:?}");
    assert!(ko[0] < 0.0, "ours did not turn it concave: {ko:?}");
    assert!(kb[0] > 1.0, "the baseline changed it: {kb:?}");
}
