//! `idrag examples`: the paper's figures as edit files (`examples/figures/`), with
//! the model each runs on; `--run DIR` writes `idrag compare`'s images for each.

use crate::edit_cmd::{compare_into, summary};
use crate::fields::{FieldArgs, Loaded};
use anyhow::{Context, Result};
use clap::Args;
use idrag_drag::EditSpec;
use std::path::PathBuf;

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
        name: "fig10b-vase-tilt-rim",
        figure: "Fig. 10b",
        model: "checkpoints/vases",
        shape: Some(0),
        params: &[],
        spec: include_str!("../../../examples/figures/fig10b-vase-tilt-rim.json"),
        shows: "on the shipped vase decoder, a pin with a 15° tilt below the rim turns the normal there by 15° (the wall flares out); the level-set pin alone turns it by about 1° (drift of the latent)",
    },
];

#[derive(Args, Debug)]
pub struct ExamplesArgs {
    /// Run each example (baseline and ours) and write DIR/NAME/compare.png and the reports.
    #[arg(long)]
    pub run: Option<PathBuf>,
    /// Only the example of this name.
    #[arg(long)]
    pub only: Option<String>,
    #[arg(long)]
    pub json: bool,
}

pub fn examples(a: ExamplesArgs) -> Result<()> {
    let chosen: Vec<&Example> = EXAMPLES
        .iter()
        .filter(|e| a.only.as_deref().is_none_or(|n| n == e.name))
        .collect();
    if chosen.is_empty() {
        anyhow::bail!(
            "--only: no example `{}` (see `idrag examples`)",
            a.only.unwrap_or_default()
        );
    }
    if a.json && a.run.is_none() {
        let v: Vec<serde_json::Value> = chosen
            .iter()
            .map(|e| serde_json::json!({"name": e.name, "figure": e.figure, "model": e.model,
                "shape": e.shape, "params": e.params, "file": format!("examples/figures/{}.json", e.name), "shows": e.shows}))
            .collect();
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    for e in chosen {
        let mut params = e
            .params
            .iter()
            .map(|p| format!(" --param {p}"))
            .collect::<String>();
        if let Some(i) = e.shape {
            params += &format!(" --shape {i}");
        }
        println!(
            "{} ({}): {}\n  idrag compare --model {}{params} --spec examples/figures/{}.json --out {}",
            e.name, e.figure, e.shows, e.model, e.name, e.name
        );
        if let Some(dir) = &a.run {
            let loaded = Loaded::load(&FieldArgs {
                model: e.model.into(),
                param: e.params.iter().map(|s| s.to_string()).collect(),
                params_file: None,
                shape: e.shape,
                latent: None,
            })?;
            let spec =
                EditSpec::from_json(e.spec).with_context(|| format!("example {}", e.name))?;
            let out = dir.join(e.name);
            let (base, ours) = compare_into(&loaded, &spec, &out, 384, 96)?;
            idrag_sdf::write_atomic(&out.join("edit.json"), e.spec.as_bytes())
                .with_context(|| format!("cannot write into `{}`", out.display()))?;
            println!("  {}", summary("baseline", &base));
            println!("  {}", summary("ours", &ours));
        }
    }
    Ok(())
}
