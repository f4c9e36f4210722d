//! The ray and point queries of a custom parry shape that wraps another
//! ([`crate::scene::contact_hull::ContactHull`] a convex polyhedron,
//! [`crate::scene::surface_contacts::SurfaceCompound`] a compound): those of the shape it wraps.

/// Implements parry's `RayCast` and `PointQuery` for `$ty` by its field `$inner`.
macro_rules! delegate_ray_and_point_queries {
    ($ty:ty, $inner:ident) => {
        impl rapier3d::parry::query::RayCast for $ty {
            fn cast_local_ray_and_get_normal(
                &self,
                ray: &rapier3d::parry::query::Ray,
                max_time_of_impact: rapier3d::parry::math::Real,
                solid: bool,
            ) -> Option<rapier3d::parry::query::RayIntersection> {
                self.$inner
                    .cast_local_ray_and_get_normal(ray, max_time_of_impact, solid)
            }
        }

        impl rapier3d::parry::query::PointQuery for $ty {
            fn project_local_point(
                &self,
                pt: rapier3d::parry::math::Vector,
                solid: bool,
            ) -> rapier3d::parry::query::PointProjection {
                self.$inner.project_local_point(pt, solid)
            }

            fn project_local_point_and_get_feature(
                &self,
                pt: rapier3d::parry::math::Vector,
            ) -> (
                rapier3d::parry::query::PointProjection,
                rapier3d::parry::shape::FeatureId,
            ) {
                self.$inner.project_local_point_and_get_feature(pt)
            }
        }
    };
}

pub(crate) use delegate_ray_and_point_queries;
