//! The shipped examples: the paper's figures as edit files (`examples/figures/`),
//! smaller edits (`examples/edits/`) and a model file (`examples/models/`), each
//! edit with the model it runs on and what it shows. Every file is embedded, so
//! `--spec NAME` and `idrag examples` work from any directory, and
//! [`write_examples`] writes them out to read and change.

use crate::bundle::{BundleOptions, Comparison, compare_into, parse_spec};
use crate::source::{ModelSource, open_editable};
use crate::{Context, Result, invalid};
use std::path::{Path, PathBuf};

/// A file of the repository's `examples/`, embedded in the binary.
#[derive(Clone, Copy, Debug)]
pub struct ShippedFile {
    /// Its path in the repository (`examples/figures/fig1-flower-close.json`).
    pub path: &'static str,
    pub text: &'static str,
}

impl ShippedFile {
    /// The file's name without folder and `.json`: what `--spec` takes.
    pub fn name(&self) -> &'static str {
        let file = self.path.rsplit('/').next().unwrap_or(self.path);
        file.strip_suffix(".json").unwrap_or(file)
    }

    /// Its path below `examples/` (`figures/fig1-flower-close.json`).
    pub fn relative(&self) -> &'static str {
        self.path.strip_prefix("examples/").unwrap_or(self.path)
    }
}

/// `shipped!("figures", "fig1")` embeds `examples/figures/fig1.json` (from the copy
/// the build script makes of `examples/`).
macro_rules! shipped {
    ($folder:literal, $name:literal) => {
        ShippedFile {
            path: concat!("examples/", $folder, "/", $name, ".json"),
            text: include_str!(concat!(
                env!("OUT_DIR"),
                "/embedded/examples/",
                $folder,
                "/",
                $name,
                ".json"
            )),
        }
    };
}

/// One shipped edit: its file, the model and parameters it runs on, the paper's
/// figure it reproduces (if any), and what it shows.
pub struct Example {
    pub figure: Option<&'static str>,
    pub model: &'static str,
    /// A checkpoint's training shape.
    pub shape: Option<usize>,
    pub params: &'static [&'static str],
    pub spec: ShippedFile,
    pub shows: &'static str,
    /// Why the example runs Adam, the paper's optimiser, instead of the default
    /// Levenberg–Marquardt (each says what LM does there, as measured): the
    /// figure's claim holds on gradient descent's path. `None`: the default solver.
    pub adam_because: Option<&'static str>,
}

/// Model files shipped as examples of the format (docs/model-files.md).
pub const MODEL_FILES: &[ShippedFile] = &[shipped!("models", "snowball")];

pub const EXAMPLES: &[Example] = &[
    Example {
        figure: Some("Fig. 1"),
        model: "flower",
        shape: None,
        params: &[],
        spec: shipped!("figures", "fig1-flower-close"),
        shows: "dragging a petal up and inward closes the flower; the curvature term inflates the petals less",
        adam_because: Some(
            "with Levenberg–Marquardt the level-set term alone hardly inflates the petals (its minimum-norm step changes the fewest parameters), so there is no inflation for the curvature term to avoid; the contrast is gradient descent's",
        ),
    },
    Example {
        figure: Some("Fig. 2"),
        model: "emoji",
        shape: None,
        params: &[],
        spec: shipped!("figures", "fig2-emoji-tilt-eyebrow"),
        shows: "a pin with a 15° tilt turns the eyebrow where it is; this emoji tilts a brow only by blending expressions (sad, surprised, skeptical), so the whole face changes with it, with either optimiser (pins on the mouth and the other brow contradict the tilt)",
        adam_because: None,
    },
    Example {
        figure: Some("Fig. 3"),
        model: "emoji",
        shape: None,
        params: &[],
        spec: shipped!("figures", "fig3-emoji-smile-more"),
        shows: "a pin on the lower lip with curvature scale α = 1.6 tightens the smile's curve",
        adam_because: None,
    },
    Example {
        figure: Some("Fig. 3"),
        model: "emoji",
        shape: None,
        params: &[],
        spec: shipped!("figures", "fig3-emoji-smile-less"),
        shows: "the same pin with α = 0.5 flattens it",
        adam_because: None,
    },
    Example {
        figure: Some("Fig. 4"),
        model: "emoji",
        shape: None,
        params: &[],
        spec: shipped!("figures", "fig4-emoji-upper-lip"),
        shows: "the level-set term reaches the target but turns the lip's curve over; the curvature term keeps it (a trade-off)",
        adam_because: None,
    },
    Example {
        figure: Some("Fig. 5"),
        model: "emoji",
        shape: None,
        params: &["happy=0.5", "laughing=0.5"],
        spec: shipped!("figures", "fig5-emoji-floating-eye"),
        shows: "opening the mouth of a half-laughing face: without the floating constraint the surprised face mixes in and the squinting eye's dome sinks and sharpens; a floating curvature constraint at its top keeps the eye's shape while the eyes move apart",
        adam_because: Some(
            "with Levenberg–Marquardt the drag alone already keeps the squinting eye (the free and the floating edit end with the same dome), so the floating constraint has nothing to show",
        ),
    },
    Example {
        figure: Some("Fig. 6"),
        model: "emoji",
        shape: None,
        params: &[],
        spec: shipped!("figures", "fig6-emoji-pinned-eyebrow"),
        shows: "without a pin the level-set drag opens the mouth with some of the surprised face, which lifts and thins the eyebrow (test); a pin on the brow's rounded end keeps the brow (the baseline's pin, level set only, nearly as well)",
        adam_because: None,
    },
    Example {
        figure: Some("Fig. 7"),
        model: "house",
        shape: None,
        params: &[],
        spec: shipped!("figures", "fig7-house-tilt-bend"),
        shows: "dragging the side wall down does not bend the house (baseline); a tilt at the target does",
        adam_because: None,
    },
    Example {
        figure: Some("Fig. 8"),
        model: "rounded-rect",
        shape: None,
        params: &["hx=0.25", "hy=0.2"],
        spec: shipped!("figures", "fig8-rounded-corner-steps"),
        shows: "a long drag of a rounded corner: fails in one step (set steps to 1), succeeds in 6",
        adam_because: Some(
            "Levenberg–Marquardt reaches this target in one step (17 iterations, residual 1e-6): failing in one step is gradient descent's",
        ),
    },
    Example {
        figure: Some("Fig. 9a"),
        model: "flower",
        shape: None,
        params: &[],
        spec: shipped!("figures", "fig9a-flower-tangential"),
        shows: "a drag tangential to a petal: the baseline leaves the flower as it is, the curvature term turns it",
        adam_because: None,
    },
    Example {
        figure: Some("Fig. 9b"),
        model: "cup",
        shape: None,
        params: &[],
        spec: shipped!("figures", "fig9b-cup-floating-rim"),
        shows: "widening the cup: the baseline thickens the wall, a floating curvature constraint on the rim keeps its thickness",
        adam_because: Some(
            "with Levenberg–Marquardt the baseline hardly thickens the wall (0.001), so the floating constraint has nothing to keep",
        ),
    },
    Example {
        figure: Some("Fig. 9c"),
        model: "snowman",
        shape: None,
        params: &[],
        spec: shipped!("figures", "fig9c-snowman-hat"),
        shows: "dragging the hat's side outward: the baseline widens the hat; the curvature term keeps its radius and tilts it, lowering the head",
        adam_because: Some(
            "with Levenberg–Marquardt the baseline widens the hat by 0.005 only, and no tilt is needed to keep its radius: ours looks like the baseline",
        ),
    },
    Example {
        figure: Some("Fig. 9c"),
        model: "snowman",
        shape: None,
        params: &[],
        spec: shipped!("figures", "fig9c-snowman-hat-pinned-neck"),
        shows: "the same drag with a pin on the neck (the body frozen, as it is not tied to the head): the hat tilts and the head keeps its height",
        adam_because: Some(
            "with Levenberg–Marquardt the same edit without the pin lowers the head by 0.002 only, so the pin has nothing to hold",
        ),
    },
    Example {
        figure: Some("Fig. 9d"),
        model: "snowman",
        shape: None,
        params: &[],
        spec: shipped!("figures", "fig9d-snowman-floating-neck"),
        shows: "dragging the body down with a floating curvature constraint on the neck carries the head along",
        adam_because: None,
    },
    Example {
        figure: Some("Fig. 10a"),
        model: "checkpoints/vases",
        shape: Some(0),
        params: &[],
        spec: shipped!("figures", "fig10a-vase-concave-rim"),
        shows: "a pin below the vase's rim with a target curvature of the other sign (α = -1, relative): both principal curvatures at the point turn negative (3.6, -0.4 to about -1.5, -1.5) and the point stays on the surface, but the wall below the rim tears: no vase in the training set has a concave top, so the latent leaves the shapes it knows (not reproduced as a clean edit)",
        adam_because: Some(
            "with Levenberg–Marquardt the point stays convex (κ 0.64, 0.33) and 0.009 off the surface",
        ),
    },
    Example {
        figure: Some("Fig. 10b"),
        model: "checkpoints/vases",
        shape: Some(0),
        params: &[],
        spec: shipped!("figures", "fig10b-vase-tilt-rim"),
        shows: "on the shipped vase decoder, a pin with a 15° tilt below the rim turns the normal there by 15° (the wall flares out); the level-set pin alone leaves it (0.0°: the pin starts satisfied, so Levenberg–Marquardt takes no step)",
        adam_because: None,
    },
    Example {
        figure: Some("Fig. 10c"),
        model: "checkpoints/tables",
        shape: Some(0),
        params: &[],
        spec: shipped!("figures", "fig10c-table-foot-widen"),
        shows: "dragging a leg's foot outward on the shipped table decoder: the level-set term alone splays the legs and narrows and shortens the foot (its profile changes); with the relative curvature term the leg thickens and the foot widens with its profile kept",
        adam_because: Some(
            "with Levenberg–Marquardt the foot widens, but the curvature along the leg changes by up to 4.0 (Adam: under 2) and the baseline's foot widens too",
        ),
    },
    Example {
        figure: Some("Fig. 10d"),
        model: "checkpoints/tables",
        shape: Some(0),
        params: &[],
        spec: shipped!("figures", "fig10d-table-raise-floating-edge"),
        shows: "raising the centre of the table top: the level-set term alone thickens the top (0.036 to 0.049) and squares its edge (its larger curvature 45 to 30); a floating relative-curvature constraint on the top's edge keeps its thickness (0.040) and its rounding (44)",
        adam_because: None,
    },
    Example {
        figure: None,
        model: "checkpoints/tables",
        shape: Some(0),
        params: &[],
        spec: shipped!("edits", "table-raise-codes"),
        shows: "raising the table top by 0.14 with the step measured in the training codes' covariance (`solver.metric: codes`): the level-set edit keeps the legs (0.118 across, −0.002) and the footprint (width −0.012, depth −0.005), where the default latent metric swells the legs by 0.014 and deepens the table by 0.039 (the full method's terms widen it under either metric: docs/edit-files.md)",
        adam_because: None,
    },
    Example {
        figure: None,
        model: "circle",
        shape: None,
        params: &[],
        spec: shipped!("edits", "circle-grow"),
        shows: "a drag outward on a circle of radius 0.35 grows it onto the target (radius 0.45); its centre is frozen",
        adam_because: None,
    },
    Example {
        figure: None,
        model: "ellipse",
        shape: None,
        params: &[],
        spec: shipped!("edits", "ellipse-tip"),
        shows: "raising the ellipse's tip by 0.08 with a floating curvature point on its top: the baseline lands the tip and bends the top; ours moves the ellipse up further and keeps the top's curvature",
        adam_because: None,
    },
    Example {
        figure: None,
        model: "circle",
        shape: None,
        params: &[],
        spec: shipped!("edits", "issue-example"),
        shows: "every constraint kind at once: a drag with orientation, curvature and a 15° tilt, a pin on top and a floating curvature point; the radius is frozen, so the circle moves toward the target (cx 0.10) and the constraints pull against each other",
        adam_because: None,
    },
];

/// The shipped example edit of this name (as `idrag examples` lists it).
pub fn example(name: &str) -> Option<&'static Example> {
    EXAMPLES.iter().find(|e| e.name() == name)
}

/// Every shipped file: the edits' and the model files.
pub fn shipped_files() -> impl Iterator<Item = ShippedFile> {
    EXAMPLES
        .iter()
        .map(|e| e.spec)
        .chain(MODEL_FILES.iter().copied())
}

/// Writes every shipped file into `dir` (`dir/figures/NAME.json`, `dir/edits/…`,
/// `dir/models/…`) and returns the paths written. Refuses, before writing anything,
/// when one of them exists: nothing already saved is replaced. The files are made in
/// a staging directory, every target folder is made and checked writable, and only
/// then are they moved into place, so a failure writes none of them.
pub fn write_examples(dir: &Path) -> Result<Vec<PathBuf>> {
    let targets: Vec<(PathBuf, ShippedFile)> = shipped_files()
        .map(|f| (dir.join(f.relative()), f))
        .collect();
    if let Some((p, _)) = targets.iter().find(|(p, _)| p.symlink_metadata().is_ok()) {
        return invalid!(
            "`{}` exists; examples are written only into new files (choose another directory)",
            p.display()
        );
    }
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create `{}`", dir.display()))?;
    let staging = crate::bundle::Staging::new(dir)?;
    let staged = |f: &ShippedFile| staging.0.join(f.relative());
    for (_, f) in &targets {
        let s = staged(f);
        std::fs::create_dir_all(s.parent().unwrap_or(&staging.0))
            .and_then(|()| std::fs::write(&s, f.text))
            .with_context(|| format!("cannot write `{}`", s.display()))?;
    }
    let folders: std::collections::BTreeSet<&Path> = targets
        .iter()
        .map(|(p, _)| p.parent().unwrap_or(dir))
        .collect();
    for folder in folders {
        std::fs::create_dir_all(folder)
            .and_then(|()| idrag_files::probe_writable(folder))
            .with_context(|| format!("cannot write into `{}`", folder.display()))?;
    }
    for (k, (p, f)) in targets.iter().enumerate() {
        if let Err(e) = std::fs::rename(staged(f), p) {
            // The ones moved already are new files: take them back out.
            for (q, _) in &targets[..k] {
                let _ = std::fs::remove_file(q);
            }
            return Err(e).with_context(|| format!("cannot write `{}`", p.display()));
        }
    }
    Ok(targets.into_iter().map(|(p, _)| p).collect())
}

impl Example {
    /// The name `--spec` and `--only` take (the edit file's name).
    pub fn name(&self) -> &'static str {
        self.spec.name()
    }

    /// The example as `idrag examples --json` lists it (with its file's path in the
    /// repository and in `idrag examples --write DIR`).
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({"name": self.name(), "figure": self.figure, "model": self.model,
            "shape": self.shape, "params": self.params,
            "file": self.spec.path, "shows": self.shows, "adam_because": self.adam_because})
    }

    /// The model's options on a command line (`--param K=V`, `--shape I`).
    pub fn model_options(&self) -> String {
        let mut s: String = self
            .params
            .iter()
            .map(|p| format!(" --param {p}"))
            .collect();
        if let Some(i) = self.shape {
            s += &format!(" --shape {i}");
        }
        s
    }

    /// The `idrag compare` command that runs it from any directory.
    pub fn command(&self) -> String {
        format!(
            "idrag compare --model {}{} --spec {} --out {}",
            self.model,
            self.model_options(),
            self.name(),
            self.name()
        )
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

    /// How messages name it.
    pub fn what(&self) -> String {
        format!("shipped example `{}`", self.name())
    }

    /// Runs the example with the baseline and the full method into `dir/NAME`
    /// (`compare.png`, both bundles, `edit.json`).
    pub fn run(
        &self,
        dir: &Path,
        progress: &mut dyn FnMut(&str, usize, usize, f64),
    ) -> Result<Comparison> {
        let mut model = open_editable(&self.source())?;
        let spec = parse_spec(self.spec.text, &self.what(), &mut model)?;
        let out = dir.join(self.name());
        let opts = BundleOptions {
            size: 384,
            mesh_resolution: 96,
        };
        let comparison = compare_into(&model, &spec, &out, opts, progress)?;
        idrag_files::write_atomic(&out.join("edit.json"), self.spec.text.as_bytes())
            .with_context(|| format!("cannot write into `{}`", out.display()))?;
        let record = RunRecord {
            name: self.name().into(),
            figure: self.figure.map(str::to_string),
            shows: self.shows.into(),
            adam_because: self.adam_because.map(str::to_string),
            command: self.command(),
            ours: RunFigures::of(&comparison.ours),
            baseline: RunFigures::of(&comparison.baseline),
        };
        crate::bundle::save_json(&record, &out.join("run.json"))?;
        Ok(comparison)
    }
}

/// What `DIR/NAME/run.json` keeps of an example's run, for [`write_index`].
#[derive(Debug, serde::Serialize, serde::Deserialize)]
pub struct RunRecord {
    pub name: String,
    pub figure: Option<String>,
    pub shows: String,
    #[serde(default)]
    pub adam_because: Option<String>,
    pub command: String,
    pub ours: RunFigures,
    pub baseline: RunFigures,
}

/// One method's solve in a [`RunRecord`].
#[derive(Debug, serde::Serialize, serde::Deserialize)]
pub struct RunFigures {
    pub method: String,
    pub iterations: usize,
    pub seconds: f64,
    pub stop_reason: String,
}

impl RunFigures {
    fn of(e: &idrag_drag::EditResult) -> RunFigures {
        RunFigures {
            method: e.report.method.to_string(),
            iterations: e.report.iterations,
            seconds: e.report.seconds,
            stop_reason: format!("{:?}", e.report.stop_reason),
        }
    }
}

/// Writes `dir/index.html`: every example run into `dir` (a `NAME/run.json` beside
/// its `compare.png`, in the order `idrag examples` lists them) on one page, each
/// picture with its caption, solver, iterations and time, for a reader to see them
/// all at once in a browser. Returns its path and how many it shows.
pub fn write_index(dir: &Path) -> Result<(PathBuf, usize)> {
    check_index(dir)?;
    let mut figures = String::new();
    let mut shown = 0;
    for e in EXAMPLES {
        let run = dir.join(e.name()).join("run.json");
        let Ok(text) = idrag_files::read_text(&run) else {
            continue;
        };
        let r: RunRecord = serde_json::from_str(&text)
            .with_context(|| format!("`{}` is not a run record", run.display()))?;
        let solve = |label: &str, f: &RunFigures| {
            format!(
                "{label}: {}, {} iterations, {:.2} s ({})",
                f.method, f.iterations, f.seconds, f.stop_reason
            )
        };
        figures += &format!(
            "<figure id=\"{name}\">\n<img src=\"{name}/compare.png\" alt=\"{name}: before, baseline, ours\">\n<figcaption><h2>{title}</h2><p>{shows}</p>{adam}<p class=\"solve\">{ours}<br>{baseline}</p><p><code>{command}</code></p></figcaption>\n</figure>\n",
            name = escape(&r.name),
            title = escape(&match &r.figure {
                Some(f) => format!("{f}: {}", r.name),
                None => r.name.clone(),
            }),
            shows = escape(&r.shows),
            adam = r.adam_because.as_deref().map_or(String::new(), |w| format!(
                "<p class=\"adam\">Runs Adam, the paper's optimiser: {}.</p>",
                escape(w)
            )),
            ours = escape(&solve("ours", &r.ours)),
            baseline = escape(&solve("baseline", &r.baseline)),
            command = escape(&r.command),
        );
        shown += 1;
    }
    let page = format!(
        "<!doctype html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>implicit-drag examples</title>\n<meta name=\"generator\" content=\"{INDEX_MARK}\">\n<style>\nbody {{ font: 14px/1.4 system-ui, sans-serif; margin: 1em 2em; color: #222; background: #f4f2ee; }}\nfigure {{ margin: 0 0 2em; padding: 1em; background: #fff; border: 1px solid #ddd; }}\nimg {{ max-width: 100%; display: block; }}\nh2 {{ font-size: 16px; margin: 0.5em 0 0.2em; }}\n.solve {{ color: #555; }}\n</style>\n</head>\n<body>\n<h1>implicit-drag examples</h1>\n<p>Each picture: before, the baseline (level set only) and ours (the full method). Made by <code>idrag examples --run</code>.</p>\n{figures}</body>\n</html>\n"
    );
    let path = dir.join("index.html");
    idrag_files::write_atomic(&path, page.as_bytes())
        .with_context(|| format!("cannot write `{}`", path.display()))?;
    Ok((path, shown))
}

/// What the index page carries to say who wrote it: a page at `DIR/index.html`
/// without it is the user's, and is not replaced.
const INDEX_MARK: &str = "idrag examples --run";

/// Refuses a run into `dir` whose `index.html` exists and is not a page
/// [`write_index`] wrote (a user's own page, a directory): the run would replace it.
/// A front end calls this before running the examples, so that nothing runs for
/// nothing.
pub fn check_index(dir: &Path) -> Result<()> {
    let path = dir.join("index.html");
    if path.symlink_metadata().is_err() {
        return Ok(());
    }
    let ours = idrag_files::read_text(&path).is_ok_and(|t| {
        t.contains(&format!(
            "<meta name=\"generator\" content=\"{INDEX_MARK}\">"
        ))
    });
    if ours {
        return Ok(());
    }
    invalid!(
        "`{}` exists and is not a page `{INDEX_MARK}` wrote; the run writes its index there, so move it away or run into another directory",
        path.display()
    )
}

/// `text` for HTML: `&`, `<`, `>` and quotes as entities.
fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_users_own_index_page_is_not_replaced() {
        let dir = std::env::temp_dir().join(format!("idrag-index-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        // No page yet, then the one write_index wrote: both may be (re)written.
        check_index(&dir).unwrap();
        write_index(&dir).unwrap();
        check_index(&dir).unwrap();
        // The user's own page: refused, before and at the write, and left as it was.
        let page = dir.join("index.html");
        std::fs::write(&page, "<p>my notes</p>").unwrap();
        let e = check_index(&dir).unwrap_err().to_string();
        assert!(
            e.contains("is not a page `idrag examples --run` wrote"),
            "{e}"
        );
        assert!(write_index(&dir).is_err());
        assert_eq!(std::fs::read_to_string(&page).unwrap(), "<p>my notes</p>");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// An example runs Adam exactly when it says why (the rest run the default).
    #[test]
    fn the_examples_that_run_adam_say_why_and_only_they() {
        for e in EXAMPLES {
            let spec = idrag_drag::EditSpec::from_json(e.spec.text).unwrap();
            let adam = spec.solver.method == idrag_drag::Optimizer::Adam;
            assert_eq!(adam, e.adam_because.is_some(), "{}", e.name());
        }
    }
}
