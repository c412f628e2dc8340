//! `idrag examples`: the shipped edits (the paper's figures and smaller ones), with
//! the model each runs on; `--run DIR` writes `idrag compare`'s images for each,
//! `--write DIR` writes the files themselves.

use crate::progress::edit_progress;
use anyhow::{Context, Result};
use clap::Args;
use idrag_app::bundle::summary;
use idrag_app::examples::{EXAMPLES, Example, check_index, write_examples, write_index};
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct ExamplesArgs {
    /// Run each example (baseline and ours) and write DIR/NAME/compare.png and the
    /// reports, and DIR/index.html with every example run into DIR.
    #[arg(long)]
    pub run: Option<PathBuf>,
    /// Write every shipped example file (edits and model files) into DIR to read and change.
    #[arg(long, conflicts_with = "run")]
    pub write: Option<PathBuf>,
    /// Only the example of this name.
    #[arg(long)]
    pub only: Option<String>,
    #[arg(long)]
    pub json: bool,
}

pub fn examples(a: ExamplesArgs) -> Result<()> {
    if let Some(dir) = &a.write {
        let written = write_examples(dir).context("--write")?;
        for p in &written {
            println!("{}", p.display());
        }
        eprintln!(
            "wrote {} example files into {}",
            written.len(),
            dir.display()
        );
        return Ok(());
    }
    let chosen: Vec<&Example> = EXAMPLES
        .iter()
        .filter(|e| a.only.as_deref().is_none_or(|n| n == e.name()))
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
    if let Some(dir) = &a.run {
        check_index(dir).context("--run")?;
    }
    for e in chosen {
        let figure = e.figure.map_or(String::new(), |f| format!(" ({f})"));
        println!("{}{figure}: {}", e.name(), e.shows);
        if let Some(why) = e.adam_because {
            println!("  runs Adam, the paper's optimiser: {why}");
        }
        println!("  {}", e.command());
        if let Some(dir) = &a.run {
            let c = e.run(dir, &mut edit_progress())?;
            println!("  {}", summary("baseline", &c.baseline));
            println!("  {}", summary("ours", &c.ours));
        }
    }
    if let Some(dir) = &a.run {
        let (index, shown) = write_index(dir)?;
        println!(
            "{}: every example run into {} ({shown}), on one page",
            index.display(),
            dir.display()
        );
    }
    Ok(())
}
