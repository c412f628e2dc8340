//! Issue 17: each decoded training glyph of `checkpoints/glyphs` has the inside
//! regions and holes of its true glyph (no spurious small contours in the stem), but
//! for the ones listed in [`STILL_WRONG`].

use super::*;
use idrag_sdf::Sdf;

/// Signs of a field on an `n × n` grid over [-1, 1]², and at the centres of its
/// `(n − 1)²` cells (marching squares' rule for the ambiguous cells).
struct Signs {
    n: usize,
    node: Vec<bool>,
    centre: Vec<bool>,
}

fn signs(sdf: &dyn Sdf, n: usize) -> Signs {
    let h = 2.0 / (n - 1) as f32;
    let eval = |m: usize, off: f32| {
        let pts: Vec<[f32; 3]> = (0..m * m)
            .map(|i| {
                [
                    -1.0 + h * ((i % m) as f32 + off),
                    -1.0 + h * ((i / m) as f32 + off),
                    0.0,
                ]
            })
            .collect();
        let mut v = vec![0.0; pts.len()];
        sdf.eval_batch(&pts, &mut v);
        v.iter().map(|f| *f < 0.0).collect::<Vec<bool>>()
    };
    Signs {
        n,
        node: eval(n, 0.0),
        centre: eval(n - 1, 0.5),
    }
}

/// Connected components of the inside, and holes: components of the outside that do
/// not touch the border. Grid nodes connect to their 4 neighbours of the same sign,
/// and across a cell's diagonal when the cell's centre has that sign too (so that
/// exactly one of a saddle cell's two diagonals connects, as marching squares'
/// contours do); the counts then do not depend on how a sharp corner meets the grid.
fn regions_and_holes(s: &Signs) -> (usize, usize) {
    let n = s.n;
    let mut label = vec![false; s.node.len()];
    let (mut regions, mut holes) = (0, 0);
    for start in 0..s.node.len() {
        if label[start] {
            continue;
        }
        let want = s.node[start];
        let mut stack = vec![start];
        label[start] = true;
        let mut touches_border = false;
        while let Some(i) = stack.pop() {
            let (x, y) = ((i % n) as i64, (i / n) as i64);
            touches_border |= x == 0 || y == 0 || x == n as i64 - 1 || y == n as i64 - 1;
            for (dx, dy) in [
                (1, 0),
                (-1, 0),
                (0, 1),
                (0, -1),
                (1, 1),
                (1, -1),
                (-1, 1),
                (-1, -1),
            ] {
                let (u, v) = (x + dx, y + dy);
                if u < 0 || v < 0 || u >= n as i64 || v >= n as i64 {
                    continue;
                }
                if dx != 0 && dy != 0 {
                    let (cx, cy) = (x.min(u) as usize, y.min(v) as usize);
                    if s.centre[cy * (n - 1) + cx] != want {
                        continue;
                    }
                }
                let j = (v * n as i64 + u) as usize;
                if !label[j] && s.node[j] == want {
                    label[j] = true;
                    stack.push(j);
                }
            }
        }
        match (want, touches_border) {
            (true, _) => regions += 1,
            (false, false) => holes += 1,
            (false, true) => {}
        }
    }
    (regions, holes)
}

#[test]
fn counting_regions_and_holes_is_right_on_analytic_masks() {
    let n = 64;
    let ring = |p: [f32; 3]| ((p[0] * p[0] + p[1] * p[1]).sqrt() - 0.5).abs() - 0.1;
    let two_discs = |p: [f32; 3]| {
        let a = ((p[0] - 0.5).powi(2) + p[1] * p[1]).sqrt() - 0.3;
        let b = ((p[0] + 0.5).powi(2) + p[1] * p[1]).sqrt() - 0.3;
        a.min(b)
    };
    // Two squares touching at a corner, which is the centre of a grid cell: one
    // region when a small disc there joins them, two when nothing does.
    let corner = |join: bool| {
        move |p: [f32; 3]| {
            let sq = |cx: f32, cy: f32| (p[0] - cx).abs().max((p[1] - cy).abs()) - 0.3;
            let disc = if join {
                (p[0] * p[0] + p[1] * p[1]).sqrt() - 0.01
            } else {
                1.0
            };
            sq(-0.3, -0.3).min(sq(0.3, 0.3)).min(disc)
        }
    };
    let count = |f: &dyn Sdf| regions_and_holes(&signs(f, n));
    assert_eq!(count(&idrag_sdf::FnSdf::new(2, ring)), (1, 1));
    assert_eq!(count(&idrag_sdf::FnSdf::new(2, two_discs)), (2, 0));
    assert_eq!(count(&idrag_sdf::FnSdf::new(2, corner(true))), (1, 0));
    assert_eq!(count(&idrag_sdf::FnSdf::new(2, corner(false))), (2, 0));
}

/// The training glyphs whose decoded topology is still wrong (issue 17's target is
/// missed for these, and the closing note says so): `glyph_0084`, a degenerate "a"
/// whose bowl is a thin sliver, decodes with an extra blob beside the sliver at
/// epochs 500, 600, 700 and 800. The test fails when the list changes either way, so a
/// retrained checkpoint that fixes it (or breaks another glyph) must update it.
const STILL_WRONG: &[&str] = &["glyph_0084"];

#[test]
fn every_decoded_training_glyph_has_the_regions_and_holes_of_its_true_glyph() {
    let run = repo().join("checkpoints/glyphs");
    let ck = idrag_model::Checkpoint::load(&run, &burn::tensor::Device::flex()).unwrap();
    let manifest = Manifest::load(&run).unwrap();
    let net = std::sync::Arc::new(idrag_model::DecoderNet::of(&ck.decoder));
    let glyph = idrag_shape::families::builtin("glyph").unwrap();
    let n = 256;
    // Each glyph on its own: on every core.
    use rayon::prelude::*;
    let wrong: Vec<(String, String)> = manifest
        .shapes
        .par_iter()
        .enumerate()
        .filter_map(|(i, e)| {
            let truth: Box<dyn Sdf> = match e.family.as_str() {
                "font" => {
                    let src = Path::new(e.source.as_deref().unwrap());
                    if !src.is_file() {
                        // The font of the base image this was trained on; .ci/run installs it.
                        assert!(
                            std::env::var_os("IDRAG_REQUIRE_BROWSER").is_none(),
                            "{} missing",
                            src.display()
                        );
                        return None;
                    }
                    let outline =
                        idrag_datasets_gen::load_glyph(src, e.character.unwrap_or('a')).unwrap();
                    Box::new(idrag_sdf::FnSdf::new(2, move |p: [f32; 3]| {
                        outline.signed_distance([p[0] as f64, p[1] as f64]) as f32
                    }))
                }
                _ => {
                    let theta: Vec<f32> = glyph
                        .params
                        .iter()
                        .map(|p| e.params[&p.name] as f32)
                        .collect();
                    let g = glyph.clone();
                    Box::new(idrag_sdf::FnSdf::new(2, move |p| g.eval_f32(&theta, p)))
                }
            };
            let decoded = idrag_model::ShapeDecoder::new(net.clone(), &ck.code(i).unwrap());
            let want = regions_and_holes(&signs(truth.as_ref(), n));
            let got = regions_and_holes(&signs(&decoded, n));
            (got != want).then(|| {
                (
                    e.name.clone(),
                    format!("{} ({i}): decoded {got:?}, true {want:?}", e.name),
                )
            })
        })
        .collect();
    let names: Vec<&str> = wrong.iter().map(|(n, _)| n.as_str()).collect();
    let lines: Vec<&str> = wrong.iter().map(|(_, l)| l.as_str()).collect();
    assert_eq!(
        names,
        STILL_WRONG,
        "{} of {} glyphs differ in (regions, holes):\n{}",
        wrong.len(),
        manifest.shapes.len(),
        lines.join("\n")
    );
}
