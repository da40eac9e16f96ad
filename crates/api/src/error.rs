//! [`ApiError`]: what a client of either front door gets for a bad request, an HTTP
//! status with the field at fault and a message (`serve` answers it as
//! `{"error": {...}}`, the ROS 2 node logs it).

pub use http::StatusCode;
use serde::{Deserialize, Serialize};

/// The body of every error answer: `{"error": {...}}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ErrorBody {
    /// The error.
    pub error: ErrorDetail,
}

/// One error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ErrorDetail {
    /// The HTTP status code.
    pub status: u16,
    /// The request field at fault (`image`, `fx`, `camera_to_robot`, ...), or `null`.
    pub field: Option<String>,
    /// What is wrong, in words.
    pub message: String,
}

/// At most this many characters of a client's input are quoted in an error message.
pub const MAX_QUOTE_CHARS: usize = 200;
/// An error message is cut to this many characters.
pub const MAX_MESSAGE_CHARS: usize = 2000;

/// The byte index where `s` passes `max` characters, if it does.
fn cut_at(s: &str, max: usize) -> Option<usize> {
    s.char_indices().nth(max).map(|(i, _)| i)
}

/// `s` quoted as `{s:?}` prints it, cut to its first [`MAX_QUOTE_CHARS`] characters and
/// `…` when longer: how an error message names what the client sent.
pub fn quote(s: &str) -> String {
    match cut_at(s, MAX_QUOTE_CHARS) {
        Some(cut) => format!("{:?}…", &s[..cut]),
        None => format!("{s:?}"),
    }
}

/// An error answer.
#[derive(Debug, Clone, PartialEq)]
pub struct ApiError {
    /// The status.
    pub status: StatusCode,
    /// The field at fault.
    pub field: Option<String>,
    /// What is wrong.
    pub message: String,
    /// Seconds for a `Retry-After` header (503).
    pub retry_after: Option<u32>,
}

impl ApiError {
    /// 400 on `field`.
    pub fn field(field: &str, message: impl Into<String>) -> Self {
        Self::new(StatusCode::BAD_REQUEST, Some(field), message)
    }

    /// An error with any status. A field name longer than 200 characters (a client's
    /// unknown field) is cut to that prefix and `…`, and a message to 2000 characters, so
    /// that no answer echoes a client's input at length (a message quotes input with
    /// [`quote`], at most 200 characters of it).
    pub fn new(status: StatusCode, field: Option<&str>, message: impl Into<String>) -> Self {
        let mut message = message.into();
        if let Some(cut) = cut_at(&message, MAX_MESSAGE_CHARS) {
            message.truncate(cut);
            message.push('…');
        }
        Self {
            status,
            field: field.map(|f| match cut_at(f, MAX_QUOTE_CHARS) {
                Some(cut) => format!("{}…", &f[..cut]),
                None => f.to_string(),
            }),
            message,
            retry_after: None,
        }
    }

    /// The JSON body.
    pub fn body(&self) -> ErrorBody {
        ErrorBody {
            error: ErrorDetail {
                status: self.status.as_u16(),
                field: self.field.clone(),
                message: self.message.clone(),
            },
        }
    }
}

impl std::fmt::Display for ApiError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.field {
            Some(field) => write!(f, "{} ({field}): {}", self.status, self.message),
            None => write!(f, "{}: {}", self.status, self.message),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quoted_input_and_messages_are_bounded() {
        assert_eq!(quote("cup"), "\"cup\"");
        let long = "é".repeat(10_000);
        let q = quote(&long);
        assert_eq!(q.chars().count(), MAX_QUOTE_CHARS + 3);
        assert!(q.ends_with("\"…"));
        let e = ApiError::new(StatusCode::BAD_REQUEST, Some(&long), long.clone());
        assert_eq!(e.field.unwrap().chars().count(), MAX_QUOTE_CHARS + 1);
        assert_eq!(e.message.chars().count(), MAX_MESSAGE_CHARS + 1);
        let short = ApiError::field("fx", "must be a finite number");
        assert_eq!(short.message, "must be a finite number");
    }
}
