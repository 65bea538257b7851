//! # common: the daemon's shared vocabulary (the bottom room)
//!
//! Holds what every other room speaks: [`ApiError`] (why a call was refused), UTC time stamps
//! ([`clock`]), the limits on every client input and on every response ([`limits`]), and
//! [`lock`].
//!
//! Uses: the journal's and the proto's types only. Must not use any other room of the daemon.

pub mod clock;
pub mod error;
pub mod limits;
mod sync;

pub use error::ApiError;
pub use sync::lock;
