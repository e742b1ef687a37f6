//! Deserializing internally tagged enums (`{"kind": "circle", …}`) so that
//! an error names the field at fault.
//!
//! serde's own `#[serde(tag = "…")]` buffers the object before it knows the
//! variant, and its errors lose the field's name (`radius_mm: "big"` reads
//! "invalid type: string, expected f64" with no field). These types instead
//! read the object, take the tag, and parse the rest as the variant's own
//! struct, keeping the path.

use serde::de::{DeserializeOwned, Error};

/// The object's fields, without the tag; and the tag.
pub fn split<'de, D: serde::Deserializer<'de>>(
    d: D,
    tag: &str,
) -> Result<(String, serde_json::Map<String, serde_json::Value>), D::Error> {
    let value = <serde_json::Value as serde::Deserialize>::deserialize(d)?;
    let serde_json::Value::Object(mut map) = value else {
        let got = match value {
            serde_json::Value::Null => "null".to_string(),
            serde_json::Value::Array(_) => "an array".to_string(),
            other => other.to_string(),
        };
        return Err(D::Error::custom(format!("expected an object with a string `{tag}`, got {got}")));
    };
    match map.remove(tag) {
        Some(serde_json::Value::String(k)) => Ok((k, map)),
        Some(other) => Err(D::Error::custom(format!("field `{tag}` must be a string, got {other}"))),
        None => Err(D::Error::custom(format!("missing field `{tag}`"))),
    }
}

/// Parses `fields` as `T`, an error naming the field.
pub fn fields<T: DeserializeOwned, E: Error>(
    fields: serde_json::Map<String, serde_json::Value>,
) -> Result<T, E> {
    crate::strict_json::from_value(&serde_json::Value::Object(fields))
        .map_err(|e| E::custom(crate::strict_json::field_message(e)))
}

/// An unknown tag value, listing the known ones.
pub fn unknown<E: Error>(tag: &str, got: &str, known: &[&str]) -> E {
    E::custom(format!("unknown {tag} `{got}`, expected one of {}", known.join(", ")))
}
