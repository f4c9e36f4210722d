//! A reader for the spec's values that take one of several forms (an object entry, the camera): the
//! form is picked by the fields given, every other field must belong to it, and each error names the
//! field at fault and lists the forms (never a serde type name). The caller adds the JSON path.

use serde::de::DeserializeOwned;
use serde_json::{Map, Value};

/// One form: its name in messages, the fields whose presence picks it, and every field it may have.
pub(super) struct Form {
    pub name: &'static str,
    pub keys: &'static [&'static str],
    pub fields: &'static [&'static str],
}

/// The forms of one kind of value.
pub(super) struct Forms {
    /// The kind with its article, as messages say it: `an object entry`, `a camera`.
    pub a_kind: &'static str,
    /// The noun after a form's name: `a `mesh` entry`, `a `preset` camera`.
    pub noun: &'static str,
    /// The forms written out for a reader: `{"builtin": NAME}, ... or {...}`.
    pub listed: &'static str,
    pub forms: &'static [Form],
}

/// Why a JSON value is none of the forms, in words that name the field and the forms.
#[derive(Debug)]
pub(super) struct FormError(pub String);

impl std::fmt::Display for FormError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// The fields of a value whose form is known, taken one at a time.
pub(super) struct Fields {
    map: Map<String, Value>,
    form: &'static str,
    forms: &'static Forms,
}

impl Forms {
    /// Picks the form of `value` (exactly one form's keys present) and checks that every field belongs
    /// to it.
    pub fn read(&'static self, value: Value) -> Result<Fields, FormError> {
        let Value::Object(map) = value else {
            return Err(FormError(format!(
                "must be {}, one of {}",
                self.a_kind, self.listed
            )));
        };
        let picked: Vec<&Form> = self
            .forms
            .iter()
            .filter(|f| f.keys.iter().any(|k| map.contains_key(*k)))
            .collect();
        let form = match picked.as_slice() {
            [one] => *one,
            [] => {
                let given: Vec<String> = map.keys().map(|k| format!("`{k}`")).collect();
                let given = match given.is_empty() {
                    true => "no field".to_string(),
                    false => format!("the fields {}", given.join(", ")),
                };
                let keys: Vec<String> = self
                    .forms
                    .iter()
                    .map(|f| format!("`{}`", f.keys[0]))
                    .collect();
                return Err(FormError(format!(
                    "has {given} but none of {}; {} is one of {}",
                    join_or(&keys),
                    self.a_kind,
                    self.listed
                )));
            }
            [a, b, ..] => {
                let first_given = |f: &Form| {
                    *f.keys
                        .iter()
                        .find(|k| map.contains_key(**k))
                        .unwrap_or(&f.keys[0])
                };
                return Err(FormError(format!(
                    "gives both `{}` and `{}`; {} is one of {}",
                    first_given(a),
                    first_given(b),
                    self.a_kind,
                    self.listed
                )));
            }
        };
        if let Some(bad) = map.keys().find(|k| !form.fields.contains(&k.as_str())) {
            return Err(FormError(format!(
                "unknown field `{bad}` in a `{}` {} (its fields: {}); {} is one of {}",
                form.name,
                self.noun,
                form.fields.join(", "),
                self.a_kind,
                self.listed
            )));
        }
        Ok(Fields {
            map,
            form: form.name,
            forms: self,
        })
    }
}

impl Fields {
    /// The picked form's name.
    pub fn form(&self) -> &'static str {
        self.form
    }

    /// An optional field (absent: `None`).
    pub fn optional<T: DeserializeOwned>(&mut self, name: &str) -> Result<Option<T>, FormError> {
        match self.map.remove(name) {
            None => Ok(None),
            Some(v) => T::deserialize(v).map(Some).map_err(|e| {
                FormError(format!(
                    "`{name}` of a `{}` {}: {e}",
                    self.form, self.forms.noun
                ))
            }),
        }
    }

    /// A field the form needs.
    pub fn required<T: DeserializeOwned>(&mut self, name: &str) -> Result<T, FormError> {
        self.optional(name)?.ok_or_else(|| {
            FormError(format!(
                "a `{}` {} needs the field `{name}`; {} is one of {}",
                self.form, self.forms.noun, self.forms.a_kind, self.forms.listed
            ))
        })
    }
}

/// `a`, `a or b`, `a, b or c`.
fn join_or(items: &[String]) -> String {
    match items {
        [] => String::new(),
        [one] => one.clone(),
        [init @ .., last] => format!("{} or {last}", init.join(", ")),
    }
}
