//! The `idrag` command line: clap subcommands that wire the library crates.
//!
//! Every subcommand is one walk along the flow of the README (data → training
//! → fields → editing → images); the logic lives in the library crates, this
//! crate only parses arguments, shows progress and reports errors.

mod bench;
mod choices;
mod commands;
mod devices;
mod edit;
mod eval;
mod examples;
mod fields;
mod geometry;
mod progress;
mod studio;
mod train;

use clap::Parser;

pub use commands::Cli;

/// Runs `idrag` with the process arguments; an error is reported on stderr.
pub fn main() -> std::process::ExitCode {
    match commands::run(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{}", report(&e));
            std::process::ExitCode::FAILURE
        }
    }
}

/// `Error: …` and, below it, the causes a reader has not read yet: the library
/// errors quote their sources, which anyhow's report would repeat line by line.
pub fn report(e: &anyhow::Error) -> String {
    let mut read = e.to_string();
    let mut out = format!("Error: {read}");
    let mut causes = Vec::new();
    for cause in e.chain().skip(1).map(|c| c.to_string()) {
        if !read.contains(&cause) {
            read.push('\n');
            read.push_str(&cause);
            causes.push(cause);
        }
    }
    if !causes.is_empty() {
        out.push_str("\n\nCaused by:");
        for c in causes {
            out.push_str("\n    ");
            out.push_str(&c);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::report;
    use anyhow::Context;

    #[test]
    fn a_report_names_each_cause_once() {
        let quoted: anyhow::Result<()> = Err(anyhow::anyhow!("`a.json` is a directory"))
            .context("cannot read `a.json`: `a.json` is a directory");
        assert_eq!(
            report(&quoted.unwrap_err()),
            "Error: cannot read `a.json`: `a.json` is a directory"
        );
        let fresh: anyhow::Result<()> =
            Err(anyhow::anyhow!("disk full")).context("cannot write `b.png`");
        assert_eq!(
            report(&fresh.unwrap_err()),
            "Error: cannot write `b.png`\n\nCaused by:\n    disk full"
        );
    }
}
