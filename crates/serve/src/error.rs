//! Errors: [`ApiError`] is what a client gets (a 4xx or 5xx with a JSON body naming the
//! field; the type is shared with the ROS 2 node, in `mtgrasp-api`), [`HttpError`] its
//! HTTP answer, [`ServeError`] what stops the server from starting.

use axum::http::{HeaderValue, header};
use axum::response::{IntoResponse, Response};
pub use mtgrasp_api::error::{ApiError, ErrorBody, quote};
use thiserror::Error;

/// What stops the server from starting or running.
#[derive(Debug, Error)]
pub enum ServeError {
    /// The network could not be loaded.
    #[error("cannot load the network: {0}")]
    Load(String),
    /// The address could not be bound.
    #[error("cannot listen on {addr}: {message}")]
    Bind {
        /// The address asked for.
        addr: String,
        /// Why.
        message: String,
    },
    /// A configuration value out of range.
    #[error("{0}")]
    Config(String),
    /// The server failed while running.
    #[error("server: {0}")]
    Io(String),
}

/// An [`ApiError`] as axum answers it: its status, `{"error": {...}}` and, for a 503, a
/// `Retry-After` header.
#[derive(Debug)]
pub(crate) struct HttpError(pub ApiError);

impl From<ApiError> for HttpError {
    fn from(e: ApiError) -> Self {
        Self(e)
    }
}

impl IntoResponse for HttpError {
    fn into_response(self) -> Response {
        let e = self.0;
        let mut r = (e.status, axum::Json(e.body())).into_response();
        if let Some(s) = e.retry_after {
            r.headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from(s));
        }
        r
    }
}
