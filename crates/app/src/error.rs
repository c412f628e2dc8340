//! The application layer's error: what went wrong, in words that name the input.

use std::error::Error as StdError;

/// Why an application task failed. `Invalid` is a user's input the task refuses;
/// `Context` wraps a library's typed error with what was being done.
#[derive(Debug, thiserror::Error)]
pub enum AppError {
    #[error("{0}")]
    Invalid(String),
    #[error("{what}: {source}")]
    Context {
        what: String,
        #[source]
        source: Box<dyn StdError + Send + Sync>,
    },
}

pub type Result<T, E = AppError> = std::result::Result<T, E>;

/// `Err(AppError::Invalid(..))` from a format string.
#[macro_export]
macro_rules! invalid {
    ($($t:tt)*) => {
        Err($crate::AppError::Invalid(format!($($t)*)))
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

/// Library errors that already name their input pass through unchanged.
macro_rules! pass_through {
    ($($t:ty),*) => {$(
        impl From<$t> for AppError {
            fn from(e: $t) -> Self {
                AppError::Invalid(e.to_string())
            }
        }
    )*};
}
pass_through!(
    idrag_drag::DragError,
    idrag_shape::ShapeError,
    idrag_model::ModelError,
    idrag_mesh::MeshError,
    idrag_limits::LimitError,
    idrag_datasets_gen::DatasetError,
    idrag_train::TrainError
);
