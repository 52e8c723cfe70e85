//! Error type of the `fusion` module (invalid configuration); never raised by sample updates,
//! which flag bad data in diagnostics instead.

/// Configuration errors. Sample updates never fail: bad samples are flagged in
/// [`crate::fusion::FilterDiagnostics`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FusionError {
    /// A sample period is not finite and positive.
    #[error("sample period `{name}` must be finite and > 0 s, got {value}")]
    InvalidSamplePeriod {
        /// Which period (`gyr_s`, `acc_s`, `mag_s`).
        name: &'static str,
        /// Value given.
        value: f64,
    },
    /// A parameter is out of its valid range.
    #[error("parameter `{name}` = {value} is invalid: {requirement}")]
    InvalidParam {
        /// Field name in [`crate::fusion::FilterParams`].
        name: &'static str,
        /// Value given.
        value: f64,
        /// What the value must satisfy.
        requirement: &'static str,
    },
}
