//! Jobs: the commands' orchestration (files, parallelism, progress, summaries).

pub mod bench;
pub mod fixture;
pub mod label;
pub mod report;
