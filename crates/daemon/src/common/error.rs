//! [`ApiError`]: why a call on the daemon's core was refused, one variant per gRPC status.

/// Why an API call was refused; each maps to one gRPC status code.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ApiError {
    /// No such run (or result).
    #[error("{0}")]
    NotFound(String),
    /// A request field is wrong.
    #[error("{field}: {message}")]
    InvalidArgument {
        /// The field's name.
        field: &'static str,
        /// What is wrong with it.
        message: String,
    },
    /// The call does not fit the run's or the bench's state.
    #[error("{0}")]
    FailedPrecondition(String),
    /// Storage failed.
    #[error("{0}")]
    Internal(String),
    /// A service the call needs (the lab's shared database) cannot be reached now.
    #[error("{0}")]
    Unavailable(String),
}

/// An [`ApiError::InvalidArgument`] for `field`.
pub(crate) fn invalid(field: &'static str, message: impl Into<String>) -> ApiError {
    ApiError::InvalidArgument {
        field,
        message: message.into(),
    }
}
