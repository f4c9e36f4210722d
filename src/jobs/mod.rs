//! Jobs: the commands' orchestration (files, parallelism, progress, summaries).

pub mod bench;
pub mod check_input;
pub mod demo;
pub mod fixture;
pub mod frame_gt;
pub mod label;
pub mod overlap;
pub mod plan;
pub mod preview;
pub mod progress;
pub mod recon;
pub mod recon_fixture;
pub mod recon_report;
pub mod render_gt;
pub mod render_job;
pub mod report;
pub mod service;
pub mod spec;
pub mod store;
pub mod tool_error;
