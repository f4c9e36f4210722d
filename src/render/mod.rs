//! Rendering. For now: a CPU silhouette / id-buffer rasteriser used to make test fixtures.

pub mod cpu_raster;
