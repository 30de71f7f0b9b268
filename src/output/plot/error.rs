//! The errors of the plotting functions.

/// Errors of the plotting functions.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlotError {
    /// Plotters failed to draw (message of the underlying error).
    #[error("plot drawing failed: {0}")]
    Drawing(String),
    /// PNG encoding failed.
    #[error("PNG encoding failed: {0}")]
    Encoding(String),
    /// Nothing to draw: zero cells, no panels or no series.
    #[error("nothing to plot: {0}")]
    EmptyInput(String),
    /// An array does not have the length implied by the other arguments.
    #[error("plot input `{what}`: expected {expected} values, got {actual}")]
    LengthMismatch {
        /// Which array (panel subtitle or series name, and component).
        what: String,
        /// Required length.
        expected: usize,
        /// Given length.
        actual: usize,
    },
    /// No finite (for logarithmic axes: finite and positive) data point in
    /// any series of a line plot, so no axis range can be chosen.
    #[error("no finite data to plot in `{0}`")]
    NoFiniteData(String),
    /// The physical extent is not finite or not increasing (`x0 < x1`,
    /// `y0 < y1`).
    #[error("invalid plot extent {0:?}: need finite x0 < x1 and y0 < y1")]
    InvalidExtent([f64; 4]),
    /// A colour range given explicitly is not finite.
    #[error("invalid colour range ({0}, {1}): bounds must be finite")]
    InvalidRange(f64, f64),
}

/// A drawing error of plotters.
pub(super) fn drawing_error<E: std::fmt::Display>(e: E) -> PlotError {
    PlotError::Drawing(e.to_string())
}
