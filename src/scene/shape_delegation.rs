//! A custom parry shape that wraps another ([`crate::scene::contact_hull::ContactHull`] a convex
//! polyhedron, [`crate::scene::surface_contacts::SurfaceCompound`] a compound): its ray and point
//! queries and its geometry (local bounds, mass, CCD thickness) are those of the shape it wraps.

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

/// Inside `impl Shape for T`: the methods that are `T.$inner`'s (local bounds, mass properties, CCD
/// thickness), `clone_dyn`, and the `Custom` shape type. `compute_aabb` each gives itself (parry's
/// default turns the local box, which is looser).
macro_rules! delegate_shape_geometry {
    ($inner:ident) => {
        fn compute_local_aabb(&self) -> rapier3d::parry::bounding_volume::Aabb {
            self.$inner.compute_local_aabb()
        }

        fn compute_local_bounding_sphere(
            &self,
        ) -> rapier3d::parry::bounding_volume::BoundingSphere {
            self.$inner.compute_local_bounding_sphere()
        }

        fn clone_dyn(&self) -> Box<dyn rapier3d::parry::shape::Shape> {
            Box::new(self.clone())
        }

        fn mass_properties(
            &self,
            density: rapier3d::parry::math::Real,
        ) -> rapier3d::parry::mass_properties::MassProperties {
            self.$inner.mass_properties(density)
        }

        fn shape_type(&self) -> rapier3d::parry::shape::ShapeType {
            rapier3d::parry::shape::ShapeType::Custom
        }

        fn as_typed_shape(&self) -> rapier3d::parry::shape::TypedShape<'_> {
            rapier3d::parry::shape::TypedShape::Custom(self)
        }

        fn ccd_thickness(&self) -> rapier3d::parry::math::Real {
            self.$inner.ccd_thickness()
        }

        fn ccd_angular_thickness(&self) -> rapier3d::parry::math::Real {
            self.$inner.ccd_angular_thickness()
        }
    };
}

pub(crate) use delegate_ray_and_point_queries;
pub(crate) use delegate_shape_geometry;
