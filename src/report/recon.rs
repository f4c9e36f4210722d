//! The reconstruction-error table of `report recon` (DESIGN section 11; the paper's "Reconstruction
//! error on LM" table): Chamfer distance of each single-view reconstruction and of the combined visible
//! parts against the CAD model, in % of the CAD diameter.

use serde::Serialize;

/// One row entry: a reconstruction (or the combination) against the CAD model.
#[derive(Debug, Clone, Serialize)]
pub struct ChamferEntry {
    /// `"view 1"`, ... or `"combined"`.
    pub name: String,
    pub mesh: String,
    /// Symmetric Chamfer distance in % of the CAD diameter.
    pub chamfer_percent: f64,
    pub chamfer_mm: f64,
    /// Mean distance from the reconstruction's samples to the CAD's, and back (mm).
    pub recon_to_cad_mm: f64,
    pub cad_to_recon_mm: f64,
    /// Surface area sampled (mm^2).
    pub area_mm2: f64,
}

/// The report of one set.
#[derive(Debug, Clone, Serialize)]
pub struct ReconReport {
    pub object: String,
    pub set: String,
    pub cad: String,
    pub cad_diameter: f64,
    pub samples: usize,
    /// The Chamfer distance (% of the diameter) between two independent sample sets of the CAD model
    /// itself: the floor that sampling alone puts under every value.
    pub sampling_floor_percent: f64,
    pub seed: u64,
    pub views: Vec<ChamferEntry>,
    pub combined: ChamferEntry,
    /// Index (0-based) of the single view with the lowest error.
    pub best_view: usize,
}

impl ReconReport {
    /// The paper's table layout: one row, a column per view and `Combined`, the lowest value in bold.
    pub fn to_markdown(&self) -> String {
        let mut s = format!(
            "# Reconstruction error: {}\n\nChamfer distance (symmetric mean nearest-neighbour distance \
             between {} area-uniform samples of each side) in % of the CAD diameter ({:.2} mm).\n\
             Set: `{}`; CAD: `{}`. Sampling alone gives {:.2}% (the CAD against itself).\n\n",
            self.object,
            self.samples,
            self.cad_diameter,
            self.set,
            self.cad,
            self.sampling_floor_percent
        );
        let all: Vec<f64> = self
            .views
            .iter()
            .chain(std::iter::once(&self.combined))
            .map(|e| e.chamfer_percent)
            .collect();
        let min = all.iter().copied().fold(f64::INFINITY, f64::min);
        s.push_str("| View |");
        for i in 0..self.views.len() {
            s.push_str(&format!(" {} |", i + 1));
        }
        s.push_str(" Combined |\n|---|");
        s.push_str(&"---|".repeat(self.views.len() + 1));
        s.push_str(&format!("\n| {} |", self.object));
        for v in all {
            if v == min {
                s.push_str(&format!(" **{v:.1}** |"));
            } else {
                s.push_str(&format!(" {v:.1} |"));
            }
        }
        s.push_str("\n\n| Part | Mesh | % diameter | mm | recon -> CAD (mm) | CAD -> recon (mm) | area (mm²) |\n");
        s.push_str("|---|---|---|---|---|---|---|\n");
        for e in self.views.iter().chain(std::iter::once(&self.combined)) {
            s.push_str(&format!(
                "| {} | `{}` | {:.2} | {:.3} | {:.3} | {:.3} | {:.0} |\n",
                e.name,
                e.mesh,
                e.chamfer_percent,
                e.chamfer_mm,
                e.recon_to_cad_mm,
                e.cad_to_recon_mm,
                e.area_mm2
            ));
        }
        s
    }
}
