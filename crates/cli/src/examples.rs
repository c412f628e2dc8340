//! `idrag examples`: the paper's figures as edit files (`examples/figures/`), with
//! the model each runs on; `--run DIR` writes `idrag compare`'s images for each.

use crate::progress::edit_progress;
use anyhow::Result;
use clap::Args;
use idrag_app::bundle::summary;
use idrag_app::examples::{EXAMPLES, Example};
use std::path::PathBuf;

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
        let v: Vec<serde_json::Value> = chosen.iter().map(|e| e.to_json()).collect();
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
            let c = e.run(dir, &mut edit_progress())?;
            let (base, ours) = (c.baseline, c.ours);
            println!("  {}", summary("baseline", &base));
            println!("  {}", summary("ours", &ours));
        }
    }
    Ok(())
}
