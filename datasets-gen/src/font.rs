//! Real fonts: a character's outline (lines, quadratic and cubic Béziers) from a
//! TrueType/OpenType file, normalised into the unit disc, with the exact distance to
//! the outline and the sign of the non-zero winding rule.

use crate::GenerateError;
use crate::sampling::DistanceSource;
use rand::{Rng, rngs::StdRng};
use std::path::{Path, PathBuf};

type P = [f64; 2];

/// One piece of an outline contour.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Segment {
    Line(P, P),
    Quad(P, P, P),
    Cubic(P, P, P, P),
}

impl Segment {
    fn at(&self, t: f64) -> P {
        let lerp = |a: P, b: P, t: f64| [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
        match *self {
            Segment::Line(a, b) => lerp(a, b, t),
            Segment::Quad(a, c, b) => lerp(lerp(a, c, t), lerp(c, b, t), t),
            Segment::Cubic(a, c1, c2, b) => {
                let (p, q, r) = (lerp(a, c1, t), lerp(c1, c2, t), lerp(c2, b, t));
                lerp(lerp(p, q, t), lerp(q, r, t), t)
            }
        }
    }
    fn deriv(&self, t: f64) -> P {
        let d = |a: P, b: P| [b[0] - a[0], b[1] - a[1]];
        let lerp = |a: P, b: P, t: f64| [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
        match *self {
            Segment::Line(a, b) => d(a, b),
            Segment::Quad(a, c, b) => {
                let v = lerp(d(a, c), d(c, b), t);
                [2.0 * v[0], 2.0 * v[1]]
            }
            Segment::Cubic(a, c1, c2, b) => {
                let (p, q, r) = (d(a, c1), d(c1, c2), d(c2, b));
                let v = lerp(lerp(p, q, t), lerp(q, r, t), t);
                [3.0 * v[0], 3.0 * v[1]]
            }
        }
    }
    fn map(&self, f: impl Fn(P) -> P) -> Segment {
        match *self {
            Segment::Line(a, b) => Segment::Line(f(a), f(b)),
            Segment::Quad(a, c, b) => Segment::Quad(f(a), f(c), f(b)),
            Segment::Cubic(a, c1, c2, b) => Segment::Cubic(f(a), f(c1), f(c2), f(b)),
        }
    }

    /// Squared distance from `p` to the segment: for a line in closed form, for curves
    /// by Newton on `(B(t) − p)·B'(t) = 0` from the best of 16 starting parameters.
    fn dist2(&self, p: P) -> f64 {
        let d2 = |q: P| (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2);
        if let Segment::Line(a, b) = *self {
            let e = [b[0] - a[0], b[1] - a[1]];
            let ee = e[0] * e[0] + e[1] * e[1];
            let t = if ee > 0.0 {
                (((p[0] - a[0]) * e[0] + (p[1] - a[1]) * e[1]) / ee).clamp(0.0, 1.0)
            } else {
                0.0
            };
            return d2([a[0] + t * e[0], a[1] + t * e[1]]);
        }
        let n = 16;
        let mut best = (f64::INFINITY, 0.0);
        for i in 0..=n {
            let t = i as f64 / n as f64;
            let v = d2(self.at(t));
            if v < best.0 {
                best = (v, t);
            }
        }
        let mut t = best.1;
        for _ in 0..8 {
            let (b, db) = (self.at(t), self.deriv(t));
            let h = 1e-6;
            let g = |t: f64| {
                let (b, db) = (self.at(t), self.deriv(t));
                (b[0] - p[0]) * db[0] + (b[1] - p[1]) * db[1]
            };
            let gt = (b[0] - p[0]) * db[0] + (b[1] - p[1]) * db[1];
            let dg =
                (g((t + h).min(1.0)) - g((t - h).max(0.0))) / ((t + h).min(1.0) - (t - h).max(0.0));
            if dg.abs() < 1e-18 {
                break;
            }
            let nt = (t - gt / dg).clamp(0.0, 1.0);
            if (nt - t).abs() < 1e-12 {
                t = nt;
                break;
            }
            t = nt;
        }
        best.0
            .min(d2(self.at(t)))
            .min(d2(self.at(0.0)))
            .min(d2(self.at(1.0)))
    }
}

/// A glyph's closed contours, in normalised coordinates.
#[derive(Clone, Debug)]
pub struct Outline {
    pub contours: Vec<Vec<Segment>>,
    /// Each contour flattened finely, for the winding rule and for sampling.
    flat: Vec<Vec<P>>,
    /// Font units → normalised: `x' = (x − centre) · scale`.
    pub centre: [f64; 2],
    pub scale: f64,
}

struct Builder {
    contours: Vec<Vec<Segment>>,
    start: P,
    last: P,
}

impl ttf_parser::OutlineBuilder for Builder {
    fn move_to(&mut self, x: f32, y: f32) {
        self.contours.push(Vec::new());
        self.start = [x as f64, y as f64];
        self.last = self.start;
    }
    fn line_to(&mut self, x: f32, y: f32) {
        let p = [x as f64, y as f64];
        if p != self.last
            && let Some(c) = self.contours.last_mut()
        {
            c.push(Segment::Line(self.last, p));
        }
        self.last = p;
    }
    fn quad_to(&mut self, x1: f32, y1: f32, x: f32, y: f32) {
        let p = [x as f64, y as f64];
        if let Some(c) = self.contours.last_mut() {
            c.push(Segment::Quad(self.last, [x1 as f64, y1 as f64], p));
        }
        self.last = p;
    }
    fn curve_to(&mut self, x1: f32, y1: f32, x2: f32, y2: f32, x: f32, y: f32) {
        let p = [x as f64, y as f64];
        if let Some(c) = self.contours.last_mut() {
            c.push(Segment::Cubic(
                self.last,
                [x1 as f64, y1 as f64],
                [x2 as f64, y2 as f64],
                p,
            ));
        }
        self.last = p;
    }
    fn close(&mut self) {
        if self.last != self.start {
            let (a, b) = (self.last, self.start);
            if let Some(c) = self.contours.last_mut() {
                c.push(Segment::Line(a, b));
            }
        }
        self.last = self.start;
    }
}

const FLAT_STEPS: usize = 32;

impl Outline {
    /// Builds an outline from contours in font units, normalising it as DeepSDF does
    /// meshes (docs/training.md, "Datasets"): centred on its bounding box, farthest point at `1/1.03`.
    pub fn from_contours(contours: Vec<Vec<Segment>>) -> Option<Outline> {
        let contours: Vec<Vec<Segment>> = contours.into_iter().filter(|c| !c.is_empty()).collect();
        let flatten = |c: &Vec<Segment>| -> Vec<P> {
            c.iter()
                .flat_map(|s| {
                    let steps = if matches!(s, Segment::Line(..)) {
                        1
                    } else {
                        FLAT_STEPS
                    };
                    (0..steps).map(move |i| s.at(i as f64 / steps as f64))
                })
                .collect()
        };
        let raw: Vec<Vec<P>> = contours.iter().map(flatten).collect();
        let all: Vec<P> = raw.iter().flatten().copied().collect();
        if all.len() < 3 {
            return None;
        }
        let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
        for p in &all {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let centre = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])];
        let far = all
            .iter()
            .map(|p| ((p[0] - centre[0]).powi(2) + (p[1] - centre[1]).powi(2)).sqrt())
            .fold(0.0, f64::max);
        if far <= 0.0 {
            return None;
        }
        let scale = 1.0 / (1.03 * far);
        let f = |p: P| [(p[0] - centre[0]) * scale, (p[1] - centre[1]) * scale];
        let contours: Vec<Vec<Segment>> = contours
            .iter()
            .map(|c| c.iter().map(|s| s.map(f)).collect())
            .collect();
        let flat = contours.iter().map(flatten).collect();
        Some(Outline {
            contours,
            flat,
            centre,
            scale,
        })
    }

    /// Exact distance to the outline.
    pub fn distance(&self, p: P) -> f64 {
        self.contours
            .iter()
            .flatten()
            .map(|s| s.dist2(p))
            .fold(f64::INFINITY, f64::min)
            .sqrt()
    }

    /// Winding number of the outline around `p` (crossings of the ray to +x).
    pub fn winding(&self, p: P) -> i32 {
        let mut w = 0;
        for c in &self.flat {
            for i in 0..c.len() {
                let (a, b) = (c[i], c[(i + 1) % c.len()]);
                let cross = (b[0] - a[0]) * (p[1] - a[1]) - (p[0] - a[0]) * (b[1] - a[1]);
                if a[1] <= p[1] {
                    if b[1] > p[1] && cross > 0.0 {
                        w += 1;
                    }
                } else if b[1] <= p[1] && cross < 0.0 {
                    w -= 1;
                }
            }
        }
        w
    }

    /// Signed distance, negative inside by the non-zero rule.
    pub fn signed_distance(&self, p: P) -> f64 {
        let d = self.distance(p);
        if self.winding(p) != 0 { -d } else { d }
    }
}

/// Loads the outline of `ch` from a TrueType/OpenType font file.
pub fn load_glyph(path: &Path, ch: char) -> Result<Outline, GenerateError> {
    let bad = |message: String| GenerateError::Font {
        path: path.into(),
        message,
    };
    let data = idrag_files::read_file(path).map_err(|e| GenerateError::io(path, e))?;
    let face = ttf_parser::Face::parse(&data, 0)
        .map_err(|e| bad(format!("not a TrueType/OpenType font ({e})")))?;
    let id = face
        .glyph_index(ch)
        .ok_or_else(|| bad(format!("has no glyph for {ch:?}")))?;
    let mut b = Builder {
        contours: Vec::new(),
        start: [0.0; 2],
        last: [0.0; 2],
    };
    face.outline_glyph(id, &mut b)
        .ok_or_else(|| bad(format!("the glyph for {ch:?} has no outline")))?;
    Outline::from_contours(b.contours)
        .ok_or_else(|| bad(format!("the glyph for {ch:?} has an empty outline")))
}

/// Every `.ttf`/`.otf` file under `dir` (recursively), sorted.
pub fn font_files(dir: &Path) -> Result<Vec<PathBuf>, GenerateError> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).map_err(|e| GenerateError::io(&d, e))? {
            let p = e.map_err(|e| GenerateError::io(&d, e))?.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| {
                let x = x.to_string_lossy().to_lowercase();
                x == "ttf" || x == "otf"
            }) {
                out.push(p);
            }
        }
    }
    out.sort();
    Ok(out)
}

impl DistanceSource for Outline {
    fn dim(&self) -> u8 {
        2
    }
    fn surface_points(&self, n: usize, rng: &mut StdRng) -> Vec<[f32; 3]> {
        let segs: Vec<(P, P)> = self
            .flat
            .iter()
            .flat_map(|c| (0..c.len()).map(move |i| (c[i], c[(i + 1) % c.len()])))
            .collect();
        let mut cdf = Vec::with_capacity(segs.len());
        let mut acc = 0.0;
        for (a, b) in &segs {
            acc += ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
            cdf.push(acc);
        }
        (0..n)
            .map(|_| {
                let u = rng.random::<f64>() * acc;
                let i = cdf.partition_point(|&c| c < u).min(cdf.len() - 1);
                let t: f64 = rng.random();
                let (a, b) = segs[i];
                [
                    (a[0] + t * (b[0] - a[0])) as f32,
                    (a[1] + t * (b[1] - a[1])) as f32,
                    0.0,
                ]
            })
            .collect()
    }
    fn signed_distance(&self, p: [f32; 3]) -> f32 {
        Outline::signed_distance(self, [p[0] as f64, p[1] as f64]) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_square_with_a_quadratic_side_has_exact_distances() {
        // Unit square, its top side a straight quadratic (control point on the line):
        // distances and signs must be those of the square.
        let c = vec![
            Segment::Line([0.0, 0.0], [1.0, 0.0]),
            Segment::Line([1.0, 0.0], [1.0, 1.0]),
            Segment::Quad([1.0, 1.0], [0.3, 1.0], [0.0, 1.0]),
            Segment::Line([0.0, 1.0], [0.0, 0.0]),
        ];
        let o = Outline::from_contours(vec![c]).unwrap();
        // Normalised: centre (0.5, 0.5), scale 1 / (1.03 · √0.5).
        let s = o.scale;
        let at = |x: f64, y: f64| [(x - 0.5) * s, (y - 0.5) * s];
        assert!((o.signed_distance(at(0.5, 0.5)) + 0.5 * s).abs() < 1e-9);
        assert!((o.signed_distance(at(0.5, 1.2)) - 0.2 * s).abs() < 1e-9);
        assert!((o.signed_distance(at(1.3, 1.4)) - 0.5 * s).abs() < 1e-9);
        assert!((o.signed_distance(at(0.9, 0.5)) + 0.1 * s).abs() < 1e-9);
    }

    #[test]
    fn circle_of_cubics_is_within_bezier_error() {
        // Four cubic quarter-circles (k = 0.5523): the distance to the curves agrees with
        // the distance to the true circle to the approximation's 3e-4 radial error.
        let k = 0.552284749831;
        let q = |a: P, b: P, c1: P, c2: P| Segment::Cubic(a, c1, c2, b);
        let c = vec![
            q([1.0, 0.0], [0.0, 1.0], [1.0, k], [k, 1.0]),
            q([0.0, 1.0], [-1.0, 0.0], [-k, 1.0], [-1.0, k]),
            q([-1.0, 0.0], [0.0, -1.0], [-1.0, -k], [-k, -1.0]),
            q([0.0, -1.0], [1.0, 0.0], [k, -1.0], [1.0, -k]),
        ];
        let o = Outline::from_contours(vec![c]).unwrap();
        let r = 1.0 / 1.03;
        for (x, y) in [(0.0f64, 0.0f64), (0.3, 0.2), (0.9, 0.5), (-0.2, -0.99)] {
            let exact = (x * x + y * y).sqrt() - r;
            let d = o.signed_distance([x, y]);
            assert!(
                (d - exact).abs() < 3e-4 * r + 1e-6,
                "({x}, {y}): {d} vs {exact}"
            );
        }
    }
}
