//! The API's refusals: a status and a message for the page (`{"error": "..."}`).
//! A failure of the application or a library keeps its type up to here, and its
//! [`ErrorKind`] chooses the status: a wrong input or numbers that failed are a
//! 422, a file that could not be read or written and a bug are a 500.

use axum::Json;
use axum::extract::rejection::{JsonRejection, QueryRejection};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use idrag_app::{AppError, ErrorKind};

/// A refusal: the status and a message for the page.
#[derive(Debug)]
pub(crate) struct ApiError {
    pub(crate) status: StatusCode,
    pub(crate) message: String,
}

pub(crate) type ApiResult<T> = Result<T, ApiError>;

impl ApiError {
    pub(crate) fn new(status: StatusCode, message: impl Into<String>) -> ApiError {
        ApiError {
            status,
            message: message.into(),
        }
    }
    pub(crate) fn bad(message: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, message)
    }
    pub(crate) fn conflict(message: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::CONFLICT, message)
    }
    pub(crate) fn busy(message: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::SERVICE_UNAVAILABLE, message)
    }
    pub(crate) fn not_found(message: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::NOT_FOUND, message)
    }
}

/// The status of a failure of this kind.
pub(crate) fn status_of(kind: ErrorKind) -> StatusCode {
    match kind {
        ErrorKind::Input | ErrorKind::Numerical => StatusCode::UNPROCESSABLE_ENTITY,
        ErrorKind::Io | ErrorKind::Internal => StatusCode::INTERNAL_SERVER_ERROR,
    }
}

impl From<AppError> for ApiError {
    fn from(e: AppError) -> ApiError {
        ApiError::new(status_of(e.kind()), e.to_string())
    }
}

impl From<idrag_limits::LimitError> for ApiError {
    fn from(e: idrag_limits::LimitError) -> ApiError {
        ApiError::bad(e.to_string())
    }
}

impl From<idrag_drag::DragError> for ApiError {
    fn from(e: idrag_drag::DragError) -> ApiError {
        AppError::from(e).into()
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        (
            self.status,
            Json(serde_json::json!({"error": self.message})),
        )
            .into_response()
    }
}

impl From<JsonRejection> for ApiError {
    fn from(r: JsonRejection) -> ApiError {
        ApiError::new(r.status(), format!("request body: {}", r.body_text()))
    }
}

impl From<QueryRejection> for ApiError {
    fn from(r: QueryRejection) -> ApiError {
        ApiError::new(r.status(), format!("query: {}", r.body_text()))
    }
}

/// A poisoned lock only means a panic elsewhere: go on rather than fail every
/// request ([`idrag_files::lock`]).
pub(crate) use idrag_files::lock;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_status_follows_the_kind_not_the_text() {
        let input: ApiError = AppError::input("size", "must be 16..=1024").into();
        assert_eq!(input.status, StatusCode::UNPROCESSABLE_ENTITY);
        let diverged: ApiError = idrag_drag::DragError::NonFinite {
            iteration: 4,
            advice: "shorten each increment",
        }
        .into();
        assert_eq!(diverged.status, StatusCode::UNPROCESSABLE_ENTITY);
        let bug: ApiError = AppError::Internal("the solver".into()).into();
        assert_eq!(bug.status, StatusCode::INTERNAL_SERVER_ERROR);
        let io = std::fs::read("/nonexistent/studio");
        let io: ApiError = idrag_app::Context::context(io, "reading")
            .unwrap_err()
            .into();
        assert_eq!(io.status, StatusCode::INTERNAL_SERVER_ERROR);
    }
}
