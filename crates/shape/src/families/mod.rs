//! Built-in model families: the primitives, `table`, `vase` and `glyph`.
//!
//! Each family is a function returning a [`Model`] whose parameters carry a
//! default, a range and a meaning (shown by `idrag models`). Shapes fit the
//! domain (docs/method.md, "Fields"): the unit ball (3D) or `[-1, 1]²` (2D) for any parameter
//! values in range.

mod glyph;
mod paper;
mod primitives;
mod table;
mod vase;

use crate::{Model, ShapeError};

/// A built-in model: its name, what it is, and how to build it.
pub struct Family {
    pub name: &'static str,
    pub summary: &'static str,
    pub build: fn() -> Model,
}

/// Every built-in model, primitives first.
pub fn all() -> Vec<Family> {
    let mut v = primitives::families();
    v.push(Family {
        name: "table",
        summary: "a table: top, four tapered legs, apron and stretchers (12 parameters)",
        build: table::table,
    });
    v.push(Family {
        name: "vase",
        summary: "a vase: a hollow revolved profile with foot, lip and handles (23 parameters)",
        build: vase::vase,
    });
    v.push(Family {
        name: "glyph",
        summary: "a procedural letter \"a\" (2D, 9 parameters)",
        build: glyph::glyph,
    });
    v.push(Family {
        name: "emoji",
        summary: "the paper's emoji: a face between 7 key expressions (2D, 7 parameters)",
        build: paper::emoji,
    });
    v.push(Family {
        name: "flower",
        summary: "the paper's flower: petals turned, opened, bent, thickened (6 parameters)",
        build: paper::flower,
    });
    v.push(Family {
        name: "cup",
        summary: "the paper's cup: width, wall, height, rounded rim, handle (11 parameters)",
        build: paper::cup,
    });
    v.push(Family {
        name: "snowman",
        summary: "the paper's snowman: body, head, hat with tilt, neck (11 parameters)",
        build: paper::snowman,
    });
    v.push(Family {
        name: "house",
        summary: "the paper's house: walls, roof, door, windows, bend and twist (20 parameters)",
        build: paper::house,
    });
    v
}

/// The built-in model called `name`.
pub fn builtin(name: &str) -> Result<Model, ShapeError> {
    let fams = all();
    match fams.iter().find(|f| f.name == name) {
        Some(f) => Ok((f.build)()),
        None => Err(ShapeError::UnknownModel {
            name: name.into(),
            known: fams.iter().map(|f| f.name).collect::<Vec<_>>().join(", "),
        }),
    }
}

/// The families whose random instances make datasets (`idrag gen FAMILY`).
pub const DATASET_FAMILIES: [&str; 3] = ["table", "vase", "glyph"];

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// The paper's models have the paper's parameter counts, and second
    /// derivatives (central differences of the field) exist and are finite at
    /// surface points found along rays from the centre.
    #[test]
    fn the_paper_models_have_their_parameter_counts_and_smooth_surfaces() {
        for (name, count) in [
            ("emoji", 7),
            ("flower", 6),
            ("cup", 11),
            ("snowman", 11),
            ("house", 20),
        ] {
            let m = builtin(name).unwrap();
            assert_eq!(m.params.len(), count, "{name}");
            assert!(
                m.params
                    .iter()
                    .all(|p| !p.meaning.is_empty() && p.min < p.max)
            );
            let theta = m.defaults();
            let d = m.dim as usize;
            let f = |x: &[f64]| m.eval_f64(&theta, &[x[0], x[1], x.get(2).copied().unwrap_or(0.0)]);
            let mut found = 0;
            for k in 0..24 {
                let a = k as f64 * 2.399963;
                let dir: Vec<f64> = if d == 2 {
                    vec![a.cos(), a.sin()]
                } else {
                    let y = 1.0 - 2.0 * (k as f64 + 0.5) / 24.0;
                    let r = (1.0 - y * y).sqrt();
                    vec![r * a.cos(), y, r * a.sin()]
                };
                // Last sign change walking inward from radius 1.
                let at = |t: f64| dir.iter().map(|v| v * t).collect::<Vec<f64>>();
                let Some(i) = (0..200).find(|&i| {
                    let t = 1.0 - i as f64 * 0.005;
                    f(&at(t)) > 0.0 && f(&at(t - 0.005)) <= 0.0
                }) else {
                    continue;
                };
                let (mut lo, mut hi) = (1.0 - i as f64 * 0.005 - 0.005, 1.0 - i as f64 * 0.005);
                for _ in 0..50 {
                    let mid = 0.5 * (lo + hi);
                    if f(&at(mid)) > 0.0 {
                        hi = mid
                    } else {
                        lo = mid
                    }
                }
                let x = at(0.5 * (lo + hi));
                let h = 1e-4;
                for c in 0..d {
                    let mut xp = x.clone();
                    let mut xm = x.clone();
                    xp[c] += h;
                    xm[c] -= h;
                    let second = (f(&xp) - 2.0 * f(&x) + f(&xm)) / (h * h);
                    assert!(second.is_finite(), "{name} at {x:?}");
                }
                found += 1;
            }
            assert!(found >= 8, "{name}: only {found} surface points found");
        }
    }

    /// Every built-in builds, and for random parameters its surface lies inside the domain:
    /// the field is positive on the domain's boundary and negative somewhere inside.
    #[test]
    fn families_fit_the_domain() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        for f in all() {
            let m = (f.build)();
            // Primitives fit at their defaults; the dataset families for any parameters.
            let trials = if DATASET_FAMILIES.contains(&f.name) {
                40
            } else {
                1
            };
            for trial in 0..trials {
                let theta = if trial == 0 {
                    m.defaults()
                } else {
                    m.sample(&mut rng)
                };
                let mut min_inside = f64::MAX;
                let n = 24;
                for i in 0..n {
                    for j in 0..n {
                        for k in 0..(if m.dim == 3 { n } else { 1 }) {
                            let c = |i: usize| -1.0 + 2.0 * (i as f64 + 0.5) / n as f64;
                            let p = if m.dim == 3 {
                                vec![c(i), c(j), c(k)]
                            } else {
                                vec![c(i), c(j)]
                            };
                            min_inside = min_inside.min(m.eval_f64(&theta, &p));
                        }
                    }
                }
                assert!(min_inside < 0.0, "{}: empty shape for {theta:?}", f.name);
                // On the boundary of the domain the field must be outside (the cylinder is
                // infinite on purpose: it has exact curvatures for the curvature tests).
                for i in 0..(if f.name == "cylinder" { 0 } else { 400 }) {
                    let a = i as f64 * 0.61803398875 * std::f64::consts::TAU;
                    let b = (i as f64 / 400.0) * std::f64::consts::PI;
                    let p = if m.dim == 3 {
                        vec![b.sin() * a.cos(), b.cos(), b.sin() * a.sin()]
                    } else {
                        let t = i as f64 / 400.0 * 8.0;
                        let (x, y) = match (t as usize) % 4 {
                            0 => (1.0, 2.0 * t.fract() - 1.0),
                            1 => (-1.0, 2.0 * t.fract() - 1.0),
                            2 => (2.0 * t.fract() - 1.0, 1.0),
                            _ => (2.0 * t.fract() - 1.0, -1.0),
                        };
                        vec![x, y]
                    };
                    let v = m.eval_f64(&theta, &p);
                    assert!(
                        v > 0.0,
                        "{}: surface reaches the domain boundary at {p:?} ({v}) for {theta:?}",
                        f.name
                    );
                }
            }
        }
    }

    #[test]
    fn dataset_families_have_the_promised_parameter_counts() {
        assert_eq!(builtin("table").unwrap().params.len(), 12);
        assert_eq!(builtin("vase").unwrap().params.len(), 23);
        assert!(builtin("glyph").unwrap().params.len() >= 8);
        assert!(builtin("teble").unwrap_err().to_string().contains("table"));
    }

    #[test]
    fn built_in_models_survive_the_json_format() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        for f in all() {
            let m = (f.build)();
            let again = Model::from_json(&m.to_json()).unwrap();
            let theta = m.sample(&mut rng);
            for p in [[0.1, 0.2, 0.3], [-0.4, 0.05, 0.2], [0.3, -0.3, -0.1]] {
                let q = &p[..m.dim as usize];
                let (a, b) = (m.eval_f64(&theta, q), again.eval_f64(&theta, q));
                assert!((a - b).abs() < 1e-12, "{}: {a} vs {b}", f.name);
            }
        }
    }
}
