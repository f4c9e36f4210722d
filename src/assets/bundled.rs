//! The environment maps of `assets/hdri` (CC0, provenance in `assets/README.md`), embedded in the binary
//! so that `lights.environment_map: "bundled"` needs no files on the machine that runs it.

/// One embedded map: its file name and its bytes (OpenEXR).
#[derive(Debug, Clone, Copy)]
pub struct BundledMap {
    pub name: &'static str,
    pub bytes: &'static [u8],
}

macro_rules! bundled {
    ($($name:literal),* $(,)?) => {
        &[$(BundledMap {
            name: $name,
            bytes: include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/hdri/", $name)),
        }),*]
    };
}

/// The bundled maps, in name order (indoor and outdoor; sun, softbox, window and overcast light).
pub const BUNDLED_HDRIS: &[BundledMap] = bundled!(
    "apartment.exr",
    "city.exr",
    "esplanade.exr",
    "forest.exr",
    "lobby.exr",
    "park.exr",
    "studio.exr",
    "sunset.exr",
    "warehouse.exr",
    "workshop.exr",
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_file_of_assets_hdri_is_bundled_in_name_order() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/hdri");
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        let bundled: Vec<&str> = BUNDLED_HDRIS.iter().map(|m| m.name).collect();
        assert_eq!(names, bundled);
        assert!(bundled.len() >= 8);
    }
}
