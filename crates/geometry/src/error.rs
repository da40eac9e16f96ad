use thiserror::Error;

/// Why a geometric quantity could not be computed.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum GeometryError {
    /// A coordinate, size or angle is NaN or infinite.
    #[error("non-finite value in {0}")]
    NonFinite(&'static str),
    /// A rectangle or box has zero (or negative) width or height.
    #[error("degenerate {what}: width {width}, height {height}")]
    Degenerate {
        /// What was degenerate ("grasp rectangle", "box").
        what: &'static str,
        /// Its width, pixels.
        width: f64,
        /// Its height, pixels.
        height: f64,
    },
    /// A value is out of its range, or inputs do not fit together.
    #[error("{0}")]
    Invalid(String),
}
