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
pub use idrag_app::device::absent_wayland_display;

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
/// An input the application refuses by its name (`cases`) is shown as its flag
/// (`--cases`), also where a context quotes it.
pub fn report(e: &anyhow::Error) -> String {
    let inputs = e
        .chain()
        .filter_map(|c| c.downcast_ref::<idrag_app::AppError>())
        .filter(|a| matches!(a, idrag_app::AppError::Input { .. }))
        .map(|a| (a.to_string(), a.naming(flag)));
    let limits = e
        .chain()
        .filter_map(idrag_app::option_limit)
        .filter(|l| !l.input.is_empty() && !l.input.starts_with('-'))
        .map(|l| {
            let named = idrag_limits::LimitError {
                input: flag(&l.input),
                ..l.clone()
            };
            (l.to_string(), named.to_string())
        });
    let flags: Vec<(String, String)> = inputs.chain(limits).collect();
    let shown = |c: &(dyn std::error::Error + 'static)| {
        flags
            .iter()
            .fold(c.to_string(), |text, (lib, cli)| text.replace(lib, cli))
    };
    let mut read = shown(e.as_ref());
    let mut out = format!("Error: {read}");
    let mut causes = Vec::new();
    for cause in e.chain().skip(1).map(shown) {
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

/// The flag of an application input: `cases` → `--cases`, `max_points` → `--max-points`.
fn flag(input: &str) -> String {
    format!("--{}", input.replace('_', "-"))
}

#[cfg(test)]
mod tests {
    use super::report;
    use anyhow::Context;

    #[test]
    fn a_refused_input_is_named_by_its_flag() {
        let e: anyhow::Error = idrag_app::AppError::input("cases", "must be at least 1").into();
        assert_eq!(report(&e), "Error: --cases must be at least 1");
        let wrapped: anyhow::Result<()> = Err(idrag_app::AppError::input(
            "max_points",
            "must be at least 1",
        ))
        .context("bench mesh");
        assert_eq!(
            report(&wrapped.unwrap_err()),
            "Error: bench mesh\n\nCaused by:\n    --max-points must be at least 1"
        );
    }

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
