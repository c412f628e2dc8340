//! The application layer's error: what went wrong, in words that name the input.
//!
//! Library errors stay typed ([`AppError::source`] is the library's own error), so a
//! front end chooses how to show them by their [`ErrorKind`], never by their text,
//! and an input the task refuses is named as the library knows it (`cases`,
//! `out`): the command line shows it as its flag (`--cases`), the studio as is
//! ([`AppError::naming`]).

use std::error::Error as StdError;

/// Why an application task failed.
#[derive(Debug, thiserror::Error)]
pub enum AppError {
    /// One named input the task refuses: `{input} {message}`, e.g. `cases` and
    /// "must be at least 1".
    #[error("{input} {message}")]
    Input {
        input: &'static str,
        message: String,
    },
    /// A refusal that is not about one input (a combination, a file's content).
    #[error("{0}")]
    Invalid(String),
    #[error(transparent)]
    Drag(#[from] idrag_drag::DragError),
    #[error(transparent)]
    Shape(#[from] idrag_shape::ShapeError),
    #[error(transparent)]
    Model(#[from] idrag_model::ModelError),
    #[error(transparent)]
    Mesh(#[from] idrag_mesh::MeshError),
    #[error(transparent)]
    Limit(#[from] idrag_limits::LimitError),
    #[error(transparent)]
    Dataset(#[from] idrag_datasets_gen::DatasetError),
    #[error(transparent)]
    Generate(#[from] idrag_datasets_gen::GenerateError),
    #[error(transparent)]
    Train(#[from] idrag_train::TrainError),
    /// A bug: code that should not fail did (a caught panic); names what stopped.
    #[error("{0} stopped on an internal error (a bug: please report it)")]
    Internal(String),
    /// A library's typed error with what was being done.
    #[error("{what}: {source}")]
    Context {
        what: String,
        #[source]
        source: Box<dyn StdError + Send + Sync>,
    },
}

pub type Result<T, E = AppError> = std::result::Result<T, E>;

/// What kind of failure an error is, for a front end to choose how to answer (the
/// studio's HTTP status, an exit code).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ErrorKind {
    /// The input is wrong: a value, a file's content, a combination of options.
    Input,
    /// The numbers failed (a NaN energy, a diverged training): the input may be
    /// right but the settings do not work for it.
    Numerical,
    /// Reading or writing a file failed.
    Io,
    /// A bug ([`AppError::Internal`]).
    Internal,
}

impl AppError {
    /// A refusal of the named input: `AppError::input("cases", "must be at least 1")`.
    pub fn input(input: &'static str, message: impl Into<String>) -> AppError {
        AppError::Input {
            input,
            message: message.into(),
        }
    }

    pub fn kind(&self) -> ErrorKind {
        kind_of(self)
    }

    /// The message with a named input shown as `name` shows it (the command line
    /// passes `|i| format!("--{i}")`); other errors read as their `Display`.
    pub fn naming(&self, name: impl Fn(&str) -> String) -> String {
        match self {
            AppError::Input { input, message } => format!("{} {message}", name(input)),
            e => e.to_string(),
        }
    }
}

/// The limit a task's own option went past, where `e` is such a refusal (the
/// application's, or a generation option's inside the dataset generator's error):
/// its input is the option's name (`samples`), for a front end to show as its own.
/// Limits met inside files (a training config's `hidden`) are not options and are
/// not found here.
pub fn option_limit<'a>(e: &'a (dyn StdError + 'static)) -> Option<&'a idrag_limits::LimitError> {
    use idrag_datasets_gen::GenerateError;
    match e.downcast_ref::<AppError>() {
        Some(AppError::Limit(l) | AppError::Generate(GenerateError::Limit(l))) => Some(l),
        Some(_) => None,
        None => match e.downcast_ref::<GenerateError>() {
            Some(GenerateError::Limit(l)) => Some(l),
            _ => None,
        },
    }
}

/// The kind of an error the application meets, wherever it stands in a chain: a
/// library's error inside an [`AppError`] or a context, an I/O error anywhere among
/// its sources (the libraries' `Io` variants carry it as theirs).
fn kind_of(e: &(dyn StdError + 'static)) -> ErrorKind {
    use idrag_drag::DragError;
    use idrag_train::TrainError;
    if let Some(a) = e.downcast_ref::<AppError>() {
        // The transparent variants forward `source()` past the library error, so
        // look at it here.
        let inner: &(dyn StdError + 'static) = match a {
            AppError::Input { .. } | AppError::Invalid(_) => return ErrorKind::Input,
            AppError::Internal(_) => return ErrorKind::Internal,
            AppError::Drag(e) => e,
            AppError::Shape(e) => e,
            AppError::Model(e) => e,
            AppError::Mesh(e) => e,
            AppError::Limit(e) => e,
            AppError::Dataset(e) => e,
            AppError::Generate(e) => e,
            AppError::Train(e) => e,
            AppError::Context { source, .. } => source.as_ref(),
        };
        return kind_of(inner);
    }
    let numerical = matches!(
        e.downcast_ref::<DragError>(),
        Some(DragError::NonFinite { .. })
    ) || matches!(
        e.downcast_ref::<TrainError>(),
        Some(TrainError::NonFinite { .. } | TrainError::Diverged { .. })
    );
    if numerical {
        return ErrorKind::Numerical;
    }
    let mut cause = Some(e);
    while let Some(c) = cause {
        if c.is::<std::io::Error>() {
            return ErrorKind::Io;
        }
        cause = c.source();
    }
    ErrorKind::Input
}

/// `Err(AppError::Invalid(..))` from a format string.
#[macro_export]
macro_rules! invalid {
    ($($t:tt)*) => {
        Err($crate::AppError::Invalid(format!($($t)*)))
    };
}

/// `Err(AppError::input(name, ..))` from an input's name and a format string:
/// `refuse!("cases", "must be at least 1")`.
#[macro_export]
macro_rules! refuse {
    ($input:literal, $($t:tt)*) => {
        Err($crate::AppError::input($input, format!($($t)*)))
    };
}

/// `.context(..)` / `.with_context(|| ..)` for library results, as anyhow has them.
pub trait Context<T> {
    fn context(self, what: impl Into<String>) -> Result<T>;
    fn with_context<S: Into<String>>(self, what: impl FnOnce() -> S) -> Result<T>;
}

impl<T, E: StdError + Send + Sync + 'static> Context<T> for std::result::Result<T, E> {
    fn context(self, what: impl Into<String>) -> Result<T> {
        self.map_err(|e| AppError::Context {
            what: what.into(),
            source: Box::new(e),
        })
    }
    fn with_context<S: Into<String>>(self, what: impl FnOnce() -> S) -> Result<T> {
        self.map_err(|e| AppError::Context {
            what: what().into(),
            source: Box::new(e),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn library_errors_keep_their_type_and_kind() {
        let drag: AppError = idrag_drag::DragError::NonFinite {
            iteration: 3,
            advice: "shorten each increment",
        }
        .into();
        assert!(matches!(drag, AppError::Drag(_)));
        assert_eq!(drag.kind(), ErrorKind::Numerical);
        let io = std::fs::read("/nonexistent/idrag").context("cannot read `/nonexistent/idrag`");
        let io = io.unwrap_err();
        assert_eq!(io.kind(), ErrorKind::Io);
        assert!(io.source().unwrap().is::<std::io::Error>());
        let wrapped: Result<()> =
            Err(AppError::input("cases", "must be at least 1")).context("bench drag");
        assert_eq!(wrapped.unwrap_err().kind(), ErrorKind::Input);
        // A library's I/O error is Io under a context too, and inside another
        // library's transparent variant.
        let missing = || std::io::Error::from(std::io::ErrorKind::NotFound);
        let mesh: Result<()> = Err(idrag_mesh::MeshError::Io {
            path: "a.obj".into(),
            source: missing(),
        })
        .context("model `a.obj`");
        assert_eq!(mesh.unwrap_err().kind(), ErrorKind::Io);
        let model = idrag_model::ModelError::Io {
            path: "ck".into(),
            source: missing(),
        };
        let train: AppError = idrag_train::TrainError::Model(model).into();
        assert_eq!(train.kind(), ErrorKind::Io);
        let parse: AppError = idrag_mesh::MeshError::Geometry("no faces".into()).into();
        assert_eq!(parse.kind(), ErrorKind::Input);
    }

    #[test]
    fn a_named_input_is_shown_as_the_front_end_names_it() {
        let e = AppError::input("cases", "must be at least 1");
        assert_eq!(e.to_string(), "cases must be at least 1");
        assert_eq!(e.naming(|i| format!("--{i}")), "--cases must be at least 1");
    }
}
