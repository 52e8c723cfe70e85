//! Everything handmocap does without a screen: the base unit's transports (USB and the simulated base
//! unit, `device`), the acquisition service that owns a connection, its live chain, recording and
//! streaming for the app and the command line (`acquisition`), sessions on disk (`recording`), what is
//! derived from them (orientations, joint angles, calibrations: `derive`), exports
//! (`export`), the clinical PDF report (`report`), real-time output (`stream`) and the BROAD orientation
//! benchmark (`broad`); `words` puts operating-system errors in words; `assessment` scores sessions clinically.
//!
//! Builds on `handmocap_core` (pure computation) and `handmocap_protocol` (the wire format); no GUI
//! crate is in its dependency tree, so headless tools and its tests never link one.

pub mod acquisition;
pub mod assessment;
pub mod atomic_file;
pub mod broad;
pub mod derive;
pub mod device;
pub mod export;
pub mod import;
pub mod recording;
pub mod report;
pub mod stream;
pub mod tsv;
pub mod validate;
pub mod words;
