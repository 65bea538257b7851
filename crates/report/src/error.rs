//! Why a certificate could not be rendered or written.

use std::path::PathBuf;

use crate::dcc::DccError;

/// Why a certificate could not be rendered or written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A plot could not be drawn.
    #[error("cannot draw the {plot} plot: {message}")]
    Plot {
        /// Which plot.
        plot: &'static str,
        /// The drawing library's message.
        message: String,
    },
    /// The DCC could not be written.
    #[error(transparent)]
    Dcc(#[from] DccError),
    /// A file or directory could not be written.
    #[error("cannot write {}: {source}", path.display())]
    Io {
        /// The path.
        path: PathBuf,
        /// The error.
        #[source]
        source: std::io::Error,
    },
}
