//! Scene import and export.
pub mod export;
