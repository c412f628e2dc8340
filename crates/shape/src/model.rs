//! A procedural model: a shape tree plus named, bounded parameters, and its JSON file format.

use crate::ShapeError;
use crate::expr::Scalar;
use crate::node::{P3, Shape};
use crate::real::Real;
use rand::Rng;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// One continuous parameter of a model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Param {
    pub name: String,
    pub default: f64,
    pub min: f64,
    pub max: f64,
    /// What the parameter does, for `idrag models`.
    #[serde(default)]
    pub meaning: String,
}

impl Param {
    pub fn new(name: &str, default: f64, min: f64, max: f64, meaning: &str) -> Param {
        Param {
            name: name.into(),
            default,
            min,
            max,
            meaning: meaning.into(),
        }
    }
}

/// A procedural implicit model `f(θ, x)`.
#[derive(Clone, Debug)]
pub struct Model {
    pub name: String,
    pub description: String,
    /// 2 or 3.
    pub dim: u8,
    pub params: Vec<Param>,
    /// The tree as written (parameters by name), for saving.
    source: Shape,
    /// The tree with parameters resolved to indices, for evaluation.
    tree: Shape,
}

/// The model file: what `Model::from_json` reads and `Model::to_json` writes.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelFile {
    name: String,
    #[serde(default)]
    description: String,
    dim: u8,
    #[serde(default)]
    params: Vec<Param>,
    shape: Shape,
}

impl Model {
    /// Builds a model, checking parameter ranges, names and the tree's dimension.
    pub fn new(
        name: &str,
        description: &str,
        params: Vec<Param>,
        shape: Shape,
    ) -> Result<Model, ShapeError> {
        let names: Vec<String> = params.iter().map(|p| p.name.clone()).collect();
        for (i, p) in params.iter().enumerate() {
            if names[..i].contains(&p.name) {
                return Err(ShapeError::Invalid(format!(
                    "parameter `{}` is defined twice",
                    p.name
                )));
            }
            if !(p.min.is_finite() && p.max.is_finite() && p.default.is_finite()) || p.min > p.max {
                return Err(ShapeError::Invalid(format!(
                    "parameter `{}` has range [{}, {}], which is not a finite interval",
                    p.name, p.min, p.max
                )));
            }
            if p.default < p.min || p.default > p.max {
                return Err(ShapeError::Invalid(format!(
                    "parameter `{}` has default {} outside its range [{}, {}]",
                    p.name, p.default, p.min, p.max
                )));
            }
        }
        let dim = shape.dim()?;
        let mut tree = shape.clone();
        tree.visit_scalars_mut(&mut |s| s.resolve(&names))?;
        let model = Model {
            name: name.into(),
            description: description.into(),
            dim,
            params,
            source: shape,
            tree,
        };
        model.check_finite()?;
        Ok(model)
    }

    /// Refuses a model whose numbers are not finite at its defaults: a radius `r/0`
    /// or `sqrt(0-r)`, a `scale` by 0. Otherwise every value, gradient and curvature
    /// would be NaN and look like a result.
    fn check_finite(&self) -> Result<(), ShapeError> {
        let theta = self.defaults();
        let mut tree = self.source.clone();
        let mut resolved = self.tree.clone();
        let mut bad: Vec<String> = Vec::new();
        let mut written = Vec::new();
        tree.visit_scalars_mut(&mut |s| {
            written.push(s.to_string());
            Ok(())
        })?;
        let mut k = 0;
        resolved.visit_scalars_mut(&mut |s| {
            let v = s.value(&theta);
            if !v.is_finite() {
                bad.push(format!("`{}` is {v}", written[k]));
            }
            k += 1;
            Ok(())
        })?;
        if !bad.is_empty() {
            return Err(ShapeError::Invalid(format!(
                "at the default parameters {}",
                bad.join(", ")
            )));
        }
        for p in [
            [0.0; 3],
            [0.5, 0.25, 0.125],
            [-0.5, -0.5, 0.5],
            [0.9, -0.9, -0.9],
        ] {
            let v = self.eval_f64(&theta, &p);
            if !v.is_finite() {
                return Err(ShapeError::Invalid(format!(
                    "the field is {v} at {:?} at the default parameters (a `scale` by 0, a division by 0, or the root or log of a negative number)",
                    &p[..self.dim as usize]
                )));
            }
        }
        Ok(())
    }

    /// Reads a model file (JSON); errors carry the line and column.
    pub fn from_json(text: &str) -> Result<Model, ShapeError> {
        let f: ModelFile = serde_json::from_str(text).map_err(|e| ShapeError::Json {
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        })?;
        let m = Model::new(&f.name, &f.description, f.params, f.shape)?;
        if m.dim != f.dim {
            return Err(ShapeError::Invalid(format!(
                "the file says \"dim\": {}, but its shape is {}D",
                f.dim, m.dim
            )));
        }
        Ok(m)
    }

    /// Writes the model file (JSON).
    pub fn to_json(&self) -> String {
        let f = ModelFile {
            name: self.name.clone(),
            description: self.description.clone(),
            dim: self.dim,
            params: self.params.clone(),
            shape: self.source.clone(),
        };
        serde_json::to_string_pretty(&f).expect("a model always serialises")
    }

    /// The tree with parameters by index.
    pub fn tree(&self) -> &Shape {
        &self.tree
    }

    /// `f(θ, p)` for any number type.
    pub fn eval<R: Real>(&self, theta: &[R], p: &P3<R>) -> R {
        self.tree.eval(theta, p)
    }

    /// `f(θ, p)` in f64; `p` has `dim` entries.
    pub fn eval_f64(&self, theta: &[f64], p: &[f64]) -> f64 {
        let z = if p.len() > 2 { p[2] } else { 0.0 };
        self.tree.eval(theta, &[p[0], p[1], z])
    }

    /// `f(θ, p)` in f32, the fast path for sampling, meshing and rendering.
    pub fn eval_f32(&self, theta: &[f32], p: [f32; 3]) -> f32 {
        self.tree.eval(theta, &p)
    }

    pub fn param_names(&self) -> Vec<&str> {
        self.params.iter().map(|p| p.name.as_str()).collect()
    }

    pub fn param_index(&self, name: &str) -> Result<usize, ShapeError> {
        self.params
            .iter()
            .position(|p| p.name == name)
            .ok_or_else(|| ShapeError::UnknownParameter(format!("{name}` of model `{}", self.name)))
    }

    pub fn defaults(&self) -> Vec<f64> {
        self.params.iter().map(|p| p.default).collect()
    }

    /// Parameters drawn uniformly in their ranges.
    pub fn sample(&self, rng: &mut impl Rng) -> Vec<f64> {
        self.params
            .iter()
            .map(|p| {
                if p.max > p.min {
                    rng.random_range(p.min..=p.max)
                } else {
                    p.min
                }
            })
            .collect()
    }

    /// Projects θ into the parameter ranges (the editor does this after each step).
    pub fn clamp(&self, theta: &mut [f64]) {
        for (t, p) in theta.iter_mut().zip(&self.params) {
            *t = t.clamp(p.min, p.max);
        }
    }

    /// The defaults with `NAME=VALUE` overrides; names and ranges are checked.
    pub fn with_overrides(&self, overrides: &[(String, f64)]) -> Result<Vec<f64>, ShapeError> {
        let mut theta = self.defaults();
        self.apply_overrides(&mut theta, overrides)?;
        Ok(theta)
    }

    /// Sets the named parameters of `theta` (each checked against its range); the
    /// others keep their values.
    pub fn apply_overrides(
        &self,
        theta: &mut [f64],
        overrides: &[(String, f64)],
    ) -> Result<(), ShapeError> {
        for (name, v) in overrides {
            let i = self.param_index(name)?;
            let p = &self.params[i];
            if !v.is_finite() || *v < p.min || *v > p.max {
                return Err(ShapeError::OutOfRange {
                    name: name.clone(),
                    value: *v,
                    min: p.min,
                    max: p.max,
                });
            }
            theta[i] = *v;
        }
        Ok(())
    }
}

impl Serialize for Scalar {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Scalar::Const(c) => s.serialize_f64(*c),
            e => s.serialize_str(&e.to_string()),
        }
    }
}

impl<'de> Deserialize<'de> for Scalar {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Scalar, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Num(f64),
            Text(String),
        }
        match Raw::deserialize(d).map_err(|_| {
            serde::de::Error::custom(
                "expected a number or an expression string such as \"width / 2\"",
            )
        })? {
            Raw::Num(v) => Ok(Scalar::Const(v)),
            Raw::Text(t) => Scalar::parse(&t).map_err(serde::de::Error::custom),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DISC: &str = r#"{
        "name": "disc", "dim": 2,
        "params": [{"name": "r", "default": 0.5, "min": 0.1, "max": 0.9, "meaning": "radius"}],
        "shape": {"op": "translate", "by": [0.1, "r / 10"], "child": {"op": "circle", "radius": "r"}}
    }"#;

    #[test]
    fn json_round_trip_evaluates_the_same() {
        let m = Model::from_json(DISC).unwrap();
        assert_eq!(m.dim, 2);
        let v = m.eval_f64(&[0.5], &[0.1, 0.05 + 0.5]);
        assert!(v.abs() < 1e-5, "{v}");
        let again = Model::from_json(&m.to_json()).unwrap();
        assert_eq!(
            again.eval_f64(&[0.3], &[0.2, 0.7]),
            m.eval_f64(&[0.3], &[0.2, 0.7])
        );
    }

    #[test]
    fn json_errors_are_located_and_named() {
        let bad = DISC.replace("\"circle\"", "\"circel\"");
        let e = Model::from_json(&bad).unwrap_err().to_string();
        assert!(e.contains("line") && e.contains("circel"), "{e}");
        let bad = DISC.replace("\"radius\": \"r\"", "\"radius\": \"q\"");
        let e = Model::from_json(&bad).unwrap_err().to_string();
        assert!(e.contains("`q`"), "{e}");
        let bad = DISC.replace("\"dim\": 2", "\"dim\": 3");
        assert!(Model::from_json(&bad).is_err());
        let bad = DISC.replace("\"default\": 0.5", "\"default\": 5");
        assert!(
            Model::from_json(&bad)
                .unwrap_err()
                .to_string()
                .contains("outside")
        );
        let e = Model::from_json("{\"name\": ").unwrap_err().to_string();
        assert!(e.contains("line 1"), "{e}");
    }

    #[test]
    fn overrides_check_names_and_ranges() {
        let m = Model::from_json(DISC).unwrap();
        assert_eq!(m.with_overrides(&[("r".into(), 0.2)]).unwrap(), vec![0.2]);
        assert!(m.with_overrides(&[("r".into(), 2.0)]).is_err());
        assert!(m.with_overrides(&[("s".into(), 0.2)]).is_err());
    }

    fn sphere_with(shape: &str) -> Result<Model, ShapeError> {
        Model::from_json(&format!(
            r#"{{"name": "s", "dim": 3,
                "params": [{{"name": "r", "default": 0.5, "min": 0.1, "max": 1.0}}],
                "shape": {shape}}}"#
        ))
    }

    #[test]
    fn a_scale_takes_one_factor_or_a_list() {
        let one =
            sphere_with(r#"{"op": "scale", "by": 2, "child": {"op": "sphere", "radius": "r"}}"#)
                .unwrap();
        let expr = sphere_with(
            r#"{"op": "scale", "by": "r * 4", "child": {"op": "sphere", "radius": "r"}}"#,
        )
        .unwrap();
        let list =
            sphere_with(r#"{"op": "scale", "by": [2], "child": {"op": "sphere", "radius": "r"}}"#)
                .unwrap();
        let p = [1.5, 0.0, 0.0];
        for m in [&one, &expr, &list] {
            let v = m.eval_f64(&m.defaults(), &p);
            assert!((v - 0.5).abs() < 1e-9, "{v} {:?}", m.tree());
        }
        let err = sphere_with(
            r#"{"op": "scale", "by": {"x": 1}, "child": {"op": "sphere", "radius": "r"}}"#,
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("a factor"), "{err}");
    }

    #[test]
    fn numbers_that_are_not_finite_at_the_defaults_are_refused() {
        // Issue 19: these printed NaN or -inf values beside plausible gradients.
        for (shape, says) in [
            (r#"{"op": "sphere", "radius": "r/0"}"#, "`(r / 0)` is inf"),
            (r#"{"op": "sphere", "radius": "sqrt(0-r)"}"#, "is NaN"),
            (r#"{"op": "sphere", "radius": "ln(r - 0.5)"}"#, "is -inf"),
            (
                r#"{"op": "scale", "by": [0], "child": {"op": "sphere", "radius": "r"}}"#,
                "`scale` by 0",
            ),
        ] {
            let err = sphere_with(shape).unwrap_err().to_string();
            assert!(err.contains(says), "{shape}: {err}");
        }
        assert!(sphere_with(r#"{"op": "sphere", "radius": "exp(ln(r))"}"#).is_ok());
    }

    #[test]
    fn a_polygon_has_a_bounded_number_of_vertices() {
        let ring = |n: usize| {
            let pts: Vec<String> = (0..n)
                .map(|i| {
                    let a = i as f64 / n as f64 * std::f64::consts::TAU;
                    format!("[{}, {}]", 0.5 * a.cos(), 0.5 * a.sin())
                })
                .collect();
            format!(
                r#"{{"name": "p", "dim": 2, "params": [], "shape": {{"op": "polygon", "points": [{}]}}}}"#,
                pts.join(",")
            )
        };
        assert!(Model::from_json(&ring(512)).is_ok());
        let err = Model::from_json(&ring(3000)).unwrap_err().to_string();
        assert!(
            err.contains("`polygon` points = 3000 is outside 3..=512"),
            "{err}"
        );
    }
}
