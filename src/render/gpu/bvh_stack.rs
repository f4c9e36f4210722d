//! Where the BVH traversal of `shaders/bvh.wgsl` keeps its stack, per backend.
//!
//! In workgroup memory by default: a WGSL function's private array is zero-filled at every call, and
//! on Mesa's lavapipe it is also spilled lane by lane, which cost the path tracer a fifth of its time
//! there (BENCHMARKS.md, "Path-traced appearance against Cycles"). On the GL backend, naga zero-fills
//! workgroup memory in the shader itself, with one store per element, and Mesa's GLSL compiler then
//! took 50 s to build the path tracer (4.6 s with a private stack, uncached). So there the stack stays in
//! private memory. The shader is written for workgroup memory; [`StackMemory::shader`] rewrites the
//! three places that name the stack.

/// The traversal stack's declaration in workgroup memory, as `shaders/bvh.wgsl` writes it.
const WORKGROUP_DECLARATION: &str = "var<workgroup> bvh_stack: array<vec2<u32>, 2048>;";
/// Its entry for the current invocation, as the traversal writes it.
const WORKGROUP_ENTRY: &str = "bvh_stack[sp * BVH_GROUP + bvh_lane]";
/// The line of `trace` after which a private stack is declared.
const STACK_POINTER: &str = "    var sp = 0u;\n";

/// Where the traversal's stack lives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StackMemory {
    Workgroup,
    Private,
}

impl StackMemory {
    /// The stack memory for a backend: private on GL, workgroup memory elsewhere.
    pub fn for_backend(backend: wgpu::Backend) -> StackMemory {
        if backend == wgpu::Backend::Gl {
            StackMemory::Private
        } else {
            StackMemory::Workgroup
        }
    }

    /// `source` (a shader that includes `shaders/bvh.wgsl`) with the traversal's stack here.
    pub fn shader(self, source: &str) -> String {
        match self {
            StackMemory::Workgroup => source.to_string(),
            StackMemory::Private => source
                .replace(WORKGROUP_DECLARATION, "")
                .replace(
                    STACK_POINTER,
                    "    var sp = 0u;\n    var bvh_stack: array<vec2<u32>, STACK>;\n",
                )
                .replace(WORKGROUP_ENTRY, "bvh_stack[sp]"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const BVH: &str = include_str!("../../../shaders/bvh.wgsl");

    #[test]
    fn the_traversal_names_its_stack_as_the_rewrite_expects() {
        assert_eq!(BVH.matches(WORKGROUP_DECLARATION).count(), 1);
        assert_eq!(BVH.matches(STACK_POINTER).count(), 1);
        assert_eq!(BVH.matches(WORKGROUP_ENTRY).count(), 2);
        // The shader's stack is the CPU traversal's, one column per invocation of a workgroup of 64.
        let stack = crate::raytrace::flat_bvh::STACK;
        assert_eq!(
            BVH.matches(&format!("const STACK: u32 = {stack}u;"))
                .count(),
            1
        );
        assert_eq!(BVH.matches("const BVH_GROUP: u32 = 64u;").count(), 1);
        assert!(WORKGROUP_DECLARATION.contains(&format!("array<vec2<u32>, {}>", stack * 64)));
    }

    #[test]
    fn both_stacks_give_valid_shaders() {
        for shader in [
            crate::render::gpu::path_trace::SHADER,
            crate::render::gpu::ray_query::SHADER,
        ] {
            for memory in [StackMemory::Workgroup, StackMemory::Private] {
                let source = memory.shader(shader);
                let module = naga::front::wgsl::parse_str(&source)
                    .unwrap_or_else(|e| panic!("{memory:?}: {}", e.emit_to_string(&source)));
                naga::valid::Validator::new(
                    naga::valid::ValidationFlags::all(),
                    naga::valid::Capabilities::empty(),
                )
                .validate(&module)
                .unwrap_or_else(|e| panic!("{memory:?}: {e:?}"));
                let workgroup = module
                    .global_variables
                    .iter()
                    .any(|(_, v)| v.space == naga::AddressSpace::WorkGroup);
                assert_eq!(workgroup, memory == StackMemory::Workgroup, "{memory:?}");
            }
        }
    }
}
