//! Jobs: the commands' orchestration (files, parallelism, progress, summaries).

pub mod fixture;
pub mod label;
