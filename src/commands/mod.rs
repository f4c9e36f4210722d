//! The commands of the CLI: each module owns its arguments and the work behind them.

pub mod bench;
pub mod check_input;
pub mod demo;
pub mod error;
pub mod fixture;
pub mod label;
pub mod preview;
pub mod recon_fixture;
pub mod recon_report;
pub mod render_gt;
