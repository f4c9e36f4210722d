//! Reading a JSON request body into a typed value the way JSON Schema reads JSON: a number with no
//! fractional part is an integer, so `"images": 8.0` is the integer 8 (JSON Schema, and so the OpenAPI
//! document, calls `8.0` an integer; serde alone would refuse it for an integer field). Errors name the
//! JSON path of the value at fault, with its line and column.

use serde::de::DeserializeOwned;
use serde_json::Value;

/// Why a body did not parse: the JSON path (`(body)` for the whole) and the message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct JsonRequestError {
    pub path: String,
    pub message: String,
}

/// Deserializes a `T` from `bytes`; where that fails, tries again with integral floats turned into
/// integers. Errors are those of the first try, which carry the line and column.
pub fn parse_json_request<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, JsonRequestError> {
    let de = &mut serde_json::Deserializer::from_slice(bytes);
    let first = match serde_path_to_error::deserialize(de) {
        Ok(v) => return Ok(v),
        Err(e) => e,
    };
    if let Ok(mut value) = serde_json::from_slice::<Value>(bytes) {
        if integral_floats_to_integers(&mut value) {
            if let Ok(v) = T::deserialize(value) {
                return Ok(v);
            }
        }
    }
    let path = first.path().to_string();
    Err(JsonRequestError {
        path: if path == "." || path == "?" {
            "(body)".into()
        } else {
            path
        },
        message: first.into_inner().to_string(),
    })
}

/// Replaces every float with no fractional part that fits an `i64` or `u64` by that integer (floats
/// keep their value: an `f64` field reads `8` as `8.0`). Returns whether anything changed.
fn integral_floats_to_integers(v: &mut Value) -> bool {
    match v {
        Value::Number(n) if n.is_f64() => {
            let f = n.as_f64().unwrap_or(f64::NAN);
            if f.is_finite() && f.fract() == 0.0 {
                if (0.0..18_446_744_073_709_551_616.0).contains(&f) {
                    *v = Value::from(f as u64);
                    return true;
                } else if (-9_223_372_036_854_775_808.0..0.0).contains(&f) {
                    *v = Value::from(f as i64);
                    return true;
                }
            }
            false
        }
        Value::Array(a) => a
            .iter_mut()
            .fold(false, |any, x| integral_floats_to_integers(x) | any),
        Value::Object(m) => m
            .values_mut()
            .fold(false, |any, x| integral_floats_to_integers(x) | any),
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(serde::Deserialize, Debug, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct T {
        n: u32,
        x: f64,
        list: Vec<i64>,
    }

    #[test]
    fn integral_floats_read_as_integers_and_errors_name_the_path() {
        let t: T = parse_json_request(br#"{"n": 8.0, "x": 2, "list": [-3.0, 4]}"#).unwrap();
        assert_eq!(
            t,
            T {
                n: 8,
                x: 2.0,
                list: vec![-3, 4]
            }
        );
        let e = parse_json_request::<T>(br#"{"n": 8.5, "x": 2, "list": []}"#).unwrap_err();
        assert_eq!(e.path, "n");
        assert!(e.message.contains("line 1 column"), "{}", e.message);
        let e = parse_json_request::<T>(br#"{"n": 1, "x": 2, "list": [1e30]}"#).unwrap_err();
        assert_eq!(e.path, "list[0]");
        let e = parse_json_request::<T>(b"{").unwrap_err();
        assert_eq!(e.path, "(body)");
    }
}
