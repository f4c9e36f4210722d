//! Reports: the accuracy of the back-face visibility rule against ray tracing (DESIGN section 9), as
//! JSON, Markdown and a bar chart (SVG and PNG).

pub(crate) mod canvas;
pub mod chart;
pub(crate) mod contact_sheet;
pub(crate) mod font;
pub(crate) mod preview;
pub(crate) mod recon;
pub(crate) mod visibility;
