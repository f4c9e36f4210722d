//! Reports: the accuracy of the back-face visibility rule against ray tracing (DESIGN section 9), as
//! JSON, Markdown and a bar chart (SVG and PNG).

pub mod canvas;
pub mod chart;
pub mod contact_sheet;
pub mod font;
pub mod preview;
pub mod recon;
pub mod visibility;
