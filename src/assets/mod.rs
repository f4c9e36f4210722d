//! Assets that make images look real: the environment maps built into the binary ([`bundled`]) and,
//! for machines with internet, CC0 HDRIs and material sets fetched from Poly Haven and ambientCG
//! ([`fetch`]). Used by `commands` and `pipeline`; uses only `util`.

pub mod bundled;
pub mod fetch;
