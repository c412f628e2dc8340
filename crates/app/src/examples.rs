//! The paper's figures as edit files (`examples/figures/`), each with the model it
//! runs on and what the paper says it shows. The files are embedded, so the table
//! works from any directory.

use crate::bundle::{BundleOptions, Comparison, compare_into};
use crate::source::{ModelSource, open_editable};
use crate::{Context, Result};
use idrag_drag::EditSpec;
use std::path::Path;

/// One figure: its edit file (embedded, so the command works from anywhere), the
/// model and parameters it runs on, and what the paper says it shows.
pub struct Example {
    pub name: &'static str,
    pub figure: &'static str,
    pub model: &'static str,
    /// A checkpoint's training shape.
    pub shape: Option<usize>,
    pub params: &'static [&'static str],
    pub spec: &'static str,
    pub shows: &'static str,
}

pub const EXAMPLES: &[Example] = &[
    Example {
        name: "fig1-flower-close",
        figure: "Fig. 1",
        model: "flower",
        shape: None,
        params: &[],
        spec: include_str!("../../../examples/figures/fig1-flower-close.json"),
        shows: "dragging a petal up and inward closes the flower; the curvature term inflates the petals less",
    },
    Example {
        name: "fig2-emoji-tilt-eyebrow",
        figure: "Fig. 2",
        model: "emoji",
        shape: None,
        params: &[],
        spec: include_str!("../../../examples/figures/fig2-emoji-tilt-eyebrow.json"),
        shows: "a pin with a 15° tilt turns the eyebrow where it is",
    },
    Example {
        name: "fig3-emoji-smile-more",
        figure: "Fig. 3",
        model: "emoji",
        shape: None,
        params: &[],
        spec: include_str!("../../../examples/figures/fig3-emoji-smile-more.json"),
        shows: "a pin on the lower lip with curvature scale α = 1.6 tightens the smile's curve",
    },
    Example {
        name: "fig3-emoji-smile-less",
        figure: "Fig. 3",
        model: "emoji",
        shape: None,
        params: &[],
        spec: include_str!("../../../examples/figures/fig3-emoji-smile-less.json"),
        shows: "the same pin with α = 0.5 flattens it",
    },
    Example {
        name: "fig4-emoji-upper-lip",
        figure: "Fig. 4",
        model: "emoji",
        shape: None,
        params: &[],
        spec: include_str!("../../../examples/figures/fig4-emoji-upper-lip.json"),
        shows: "the level-set term reaches the target but turns the lip's curve over; the curvature term keeps it (a trade-off)",
    },
    Example {
        name: "fig5-emoji-floating-eye",
        figure: "Fig. 5",
        model: "emoji",
        shape: None,
        params: &["happy=0.5", "laughing=0.5"],
        spec: include_str!("../../../examples/figures/fig5-emoji-floating-eye.json"),
        shows: "opening the mouth of a half-laughing face: without the floating constraint the surprised face mixes in and the squinting eye's dome sinks and sharpens; a floating curvature constraint at its top keeps the eye's shape while the eyes move apart",
    },
    Example {
        name: "fig6-emoji-pinned-eyebrow",
        figure: "Fig. 6",
        model: "emoji",
        shape: None,
        params: &[],
        spec: include_str!("../../../examples/figures/fig6-emoji-pinned-eyebrow.json"),
        shows: "without a pin the level-set drag opens the mouth with some of the surprised face, which lifts and thins the eyebrow (test); a pin on the brow's rounded end keeps the brow (the baseline's pin, level set only, nearly as well)",
    },
    Example {
        name: "fig7-house-tilt-bend",
        figure: "Fig. 7",
        model: "house",
        shape: None,
        params: &[],
        spec: include_str!("../../../examples/figures/fig7-house-tilt-bend.json"),
        shows: "dragging the side wall down does not bend the house (baseline); a tilt at the target does",
    },
    Example {
        name: "fig8-rounded-corner-steps",
        figure: "Fig. 8",
        model: "rounded-rect",
        shape: None,
        params: &["hx=0.25", "hy=0.2"],
        spec: include_str!("../../../examples/figures/fig8-rounded-corner-steps.json"),
        shows: "a long drag of a rounded corner: fails in one step (set steps to 1), succeeds in 6",
    },
    Example {
        name: "fig9a-flower-tangential",
        figure: "Fig. 9a",
        model: "flower",
        shape: None,
        params: &[],
        spec: include_str!("../../../examples/figures/fig9a-flower-tangential.json"),
        shows: "a drag tangential to a petal: the baseline leaves the flower as it is, the curvature term turns it",
    },
    Example {
        name: "fig9b-cup-floating-rim",
        figure: "Fig. 9b",
        model: "cup",
        shape: None,
        params: &[],
        spec: include_str!("../../../examples/figures/fig9b-cup-floating-rim.json"),
        shows: "widening the cup: the baseline thickens the wall, a floating curvature constraint on the rim keeps its thickness",
    },
    Example {
        name: "fig9c-snowman-hat",
        figure: "Fig. 9c",
        model: "snowman",
        shape: None,
        params: &[],
        spec: include_str!("../../../examples/figures/fig9c-snowman-hat.json"),
        shows: "dragging the hat's side outward: the baseline widens the hat; the curvature term keeps its radius and tilts it, lowering the head",
    },
    Example {
        name: "fig9c-snowman-hat-pinned-neck",
        figure: "Fig. 9c",
        model: "snowman",
        shape: None,
        params: &[],
        spec: include_str!("../../../examples/figures/fig9c-snowman-hat-pinned-neck.json"),
        shows: "the same drag with a pin on the neck (the body frozen, as it is not tied to the head): the hat tilts and the head keeps its height",
    },
    Example {
        name: "fig9d-snowman-floating-neck",
        figure: "Fig. 9d",
        model: "snowman",
        shape: None,
        params: &[],
        spec: include_str!("../../../examples/figures/fig9d-snowman-floating-neck.json"),
        shows: "dragging the body down with a floating curvature constraint on the neck carries the head along",
    },
    Example {
        name: "fig10a-vase-concave-rim",
        figure: "Fig. 10a",
        model: "checkpoints/vases",
        shape: Some(0),
        params: &[],
        spec: include_str!("../../../examples/figures/fig10a-vase-concave-rim.json"),
        shows: "a pin below the vase's rim with a target curvature of the other sign (α = -1, relative): both principal curvatures at the point turn negative (3.6, -0.4 to about -1.5, -1.5) and the point stays on the surface, but the wall below the rim tears: no vase in the training set has a concave top, so the latent leaves the shapes it knows (not reproduced as a clean edit)",
    },
    Example {
        name: "fig10b-vase-tilt-rim",
        figure: "Fig. 10b",
        model: "checkpoints/vases",
        shape: Some(0),
        params: &[],
        spec: include_str!("../../../examples/figures/fig10b-vase-tilt-rim.json"),
        shows: "on the shipped vase decoder, a pin with a 15° tilt below the rim turns the normal there by 15° (the wall flares out); the level-set pin alone turns it by about 1° (drift of the latent)",
    },
    Example {
        name: "fig10c-table-foot-widen",
        figure: "Fig. 10c",
        model: "checkpoints/tables",
        shape: Some(0),
        params: &[],
        spec: include_str!("../../../examples/figures/fig10c-table-foot-widen.json"),
        shows: "dragging a leg's foot outward on the shipped table decoder: the level-set term alone splays the legs and narrows and shortens the foot (its profile changes); with the relative curvature term the leg thickens and the foot widens with its profile kept",
    },
    Example {
        name: "fig10d-table-raise-floating-edge",
        figure: "Fig. 10d",
        model: "checkpoints/tables",
        shape: Some(0),
        params: &[],
        spec: include_str!("../../../examples/figures/fig10d-table-raise-floating-edge.json"),
        shows: "raising the centre of the table top: the level-set term alone thickens the top (0.036 to 0.072) and squares its edge; a floating relative-curvature constraint on the top's edge keeps it thinner (0.052) and its edge rounder",
    },
];

/// The example of this name.
pub fn example(name: &str) -> Option<&'static Example> {
    EXAMPLES.iter().find(|e| e.name == name)
}

impl Example {
    /// The example as `idrag examples --json` lists it (the edit file by its path).
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({"name": self.name, "figure": self.figure, "model": self.model,
            "shape": self.shape, "params": self.params,
            "file": format!("examples/figures/{}.json", self.name), "shows": self.shows})
    }

    /// Where the example's model comes from.
    pub fn source(&self) -> ModelSource {
        ModelSource {
            model: self.model.into(),
            params: self.params.iter().map(|s| s.to_string()).collect(),
            shape: self.shape,
            ..Default::default()
        }
    }

    /// Runs the example with the baseline and the full method into `dir/NAME`
    /// (`compare.png`, both bundles, `edit.json`).
    pub fn run(
        &self,
        dir: &Path,
        progress: &mut dyn FnMut(&str, usize, usize, f64),
    ) -> Result<Comparison> {
        let model = open_editable(&self.source())?;
        let spec =
            EditSpec::from_json(self.spec).with_context(|| format!("example {}", self.name))?;
        let out = dir.join(self.name);
        let opts = BundleOptions {
            size: 384,
            mesh_resolution: 96,
        };
        let comparison = compare_into(&model, &spec, &out, opts, progress)?;
        idrag_sdf::write_atomic(&out.join("edit.json"), self.spec.as_bytes())
            .with_context(|| format!("cannot write into `{}`", out.display()))?;
        Ok(comparison)
    }
}
