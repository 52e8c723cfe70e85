//! Error type of the `broad` module; owns error messages, never performs I/O itself.

use std::path::PathBuf;

/// Everything that can go wrong while reading or evaluating BROAD data. Messages name the file
/// and, where known, the 1-based line number.
#[derive(Debug, thiserror::Error)]
pub enum BroadError {
    /// The file could not be opened or read.
    #[error("{path}: cannot read: {}", crate::words::io_words(source))]
    Io {
        /// File concerned.
        path: PathBuf,
        /// Underlying I/O error.
        source: std::io::Error,
    },
    /// The CSV layer failed (malformed record, wrong field count, invalid UTF-8).
    #[error("{path}: line {line}: malformed CSV: {message}")]
    Csv {
        /// File concerned.
        path: PathBuf,
        /// 1-based line number (0 if unknown).
        line: u64,
        /// Description from the CSV reader.
        message: String,
    },
    /// The header line is not the expected one.
    #[error("{path}: line 1: unexpected header {found:?}, expected {expected:?}")]
    Header {
        /// File concerned.
        path: PathBuf,
        /// Header found in the file.
        found: String,
        /// Header required by the format.
        expected: String,
    },
    /// A field could not be parsed or holds an invalid value.
    #[error("{path}: line {line}: column {column}: {message}")]
    Field {
        /// File concerned.
        path: PathBuf,
        /// 1-based line number.
        line: u64,
        /// Column name.
        column: &'static str,
        /// What is wrong.
        message: String,
    },
    /// The file has a header but no data rows, or inconsistent content.
    #[error("{path}: {message}")]
    Content {
        /// File concerned.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Estimate and ground-truth sequences differ in length.
    #[error("length mismatch: {estimates} estimates for {truth} ground-truth samples")]
    LengthMismatch {
        /// Number of estimates given.
        estimates: usize,
        /// Number of ground-truth samples.
        truth: usize,
    },
    /// No sample has `movement == 1` and finite ground truth.
    #[error("no evaluated samples (movement == 1 with finite ground truth)")]
    NoEvaluatedSamples,
    /// A path given for evaluation yielded no trial file.
    #[error("{path}: no BROAD trial CSV found")]
    NoTrials {
        /// Path given.
        path: PathBuf,
    },
    /// The orientation filter could not be constructed.
    #[error("filter setup failed: {0}")]
    Filter(#[from] handmocap_core::fusion::FusionError),
}
