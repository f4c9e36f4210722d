//! The `*Input` shim of a spec section whose defaults depend on other fields: the section is read
//! `from` its input type (serde `from = ...`) and has that type's JSON schema, so the OpenAPI request
//! schema documents what a spec writes.

/// Gives `$section` the JSON schema of `$input`, the shape a spec writes it in (the section derives
/// `Deserialize` with `#[serde(from = "$input")]`).
macro_rules! schema_of_input {
    ($section:ident, $input:ty) => {
        impl schemars::JsonSchema for $section {
            fn schema_name() -> std::borrow::Cow<'static, str> {
                stringify!($section).into()
            }

            fn json_schema(generator: &mut schemars::SchemaGenerator) -> schemars::Schema {
                <$input as schemars::JsonSchema>::json_schema(generator)
            }
        }
    };
}

pub(super) use schema_of_input;
