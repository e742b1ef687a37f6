//! A request body that names some of a type's fields, laid over a whole
//! value of that type: `POST /api/runs` over `/api/config`'s defaults, a
//! run's live tuning over the tuning it has.
//!
//! The fields, their types, their bounds and their documentation stay the
//! type's own: [`Partial::over`] reads the merged object with the type's
//! own `Deserialize` (unknown fields, wrong types and shapes refused as for
//! the type itself, strictly, naming the field), and [`Partial::schema`] is
//! the type's own OpenAPI schema with no field required. Nothing is
//! declared twice, so the two cannot drift apart.

use std::marker::PhantomData;

use serde::de::DeserializeOwned;
use serde::{Deserialize, Deserializer, Serialize};
use serde_json::{Map, Value};
use utoipa::openapi::RefOr;
use utoipa::openapi::schema::Schema;

/// Some of `T`'s fields, as the request sent them.
pub struct Partial<T> {
    fields: Map<String, Value>,
    of: PhantomData<fn() -> T>,
}

impl<T> std::fmt::Debug for Partial<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_tuple("Partial").field(&self.fields).finish()
    }
}

impl<T> Default for Partial<T> {
    fn default() -> Self {
        Self { fields: Map::new(), of: PhantomData }
    }
}

impl<'de, T> Deserialize<'de> for Partial<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Ok(Self { fields: Map::deserialize(d)?, of: PhantomData })
    }
}

impl<T> Partial<T> {
    /// Whether the request named `field` (a top-level one).
    pub fn names(&self, field: &str) -> bool {
        self.fields.contains_key(field)
    }
}

impl<T: Serialize + DeserializeOwned> Partial<T> {
    /// `base` with the request's fields: an object given for an object
    /// field is merged into it field by field, any other value replaces
    /// the field (an explicit `null` too). The result is read as `T`; an
    /// error names the field at fault (`field `pos_kp`: …`).
    pub fn over(&self, base: &T) -> Result<T, String> {
        let mut v = serde_json::to_value(base).map_err(|e| e.to_string())?;
        match &mut v {
            Value::Object(into) => merge(into, &self.fields),
            _ => return Err("the base value is not an object".into()),
        }
        crate::strict_json::from_value(&v).map_err(crate::strict_json::field_message)
    }
}

fn merge(into: &mut Map<String, Value>, from: &Map<String, Value>) {
    for (k, v) in from {
        match (into.get_mut(k), v) {
            (Some(Value::Object(a)), Value::Object(b)) => merge(a, b),
            _ => {
                into.insert(k.clone(), v.clone());
            }
        }
    }
}

impl<T: utoipa::ToSchema> Partial<T> {
    /// `T`'s object schema with no field required, described by
    /// `description`, plus the request's `own` fields (each required).
    pub fn schema(description: &str, own: Vec<(&str, RefOr<Schema>)>) -> RefOr<Schema> {
        let RefOr::T(Schema::Object(mut object)) = T::schema() else {
            panic!("{} has no object schema to take fields from", T::name());
        };
        object.required.clear();
        object.description = Some(description.to_string());
        for (name, schema) in own {
            object.properties.insert(name.to_string(), schema);
            object.required.push(name.to_string());
        }
        RefOr::T(Schema::Object(object))
    }

    /// [`Partial::schema`] with only the fields `U` has too: a request for
    /// a part of `T` (a run's live tuning) documented with `T`'s own
    /// descriptions and bounds.
    pub fn schema_of_part<U: utoipa::ToSchema>(description: &str) -> RefOr<Schema> {
        let RefOr::T(Schema::Object(part)) = U::schema() else {
            panic!("{} has no object schema to take fields from", U::name());
        };
        let RefOr::T(Schema::Object(mut object)) = Self::schema(description, Vec::new()) else {
            unreachable!("Partial::schema builds an object")
        };
        object.properties.retain(|name, _| part.properties.contains_key(name));
        RefOr::T(Schema::Object(object))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
    #[serde(default, deny_unknown_fields)]
    struct Inner {
        a: f64,
        b: f64,
    }

    #[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
    #[serde(deny_unknown_fields)]
    struct Outer {
        x: f64,
        t: Option<f64>,
        inner: Inner,
    }

    impl Default for Inner {
        fn default() -> Self {
            Inner { a: 1.0, b: 2.0 }
        }
    }

    fn partial(json: &str) -> Partial<Outer> {
        serde_json::from_str(json).unwrap()
    }

    const BASE: Outer = Outer { x: 5.0, t: Some(9.0), inner: Inner { a: 7.0, b: 8.0 } };

    #[test]
    fn the_fields_given_replace_the_base_and_nested_objects_merge() {
        assert_eq!(partial("{}").over(&BASE).unwrap(), BASE);
        let p = partial(r#"{"x": 3, "inner": {"b": 4}}"#);
        assert_eq!(p.over(&BASE).unwrap(), Outer { x: 3.0, inner: Inner { a: 7.0, b: 4.0 }, ..BASE });
        assert_eq!(partial(r#"{"t": null}"#).over(&BASE).unwrap().t, None, "an explicit null is a value");
        assert!(p.names("x") && !p.names("t"));
    }

    #[test]
    fn unknown_fields_and_wrong_types_are_refused_naming_the_field() {
        let e = partial(r#"{"y": 1}"#).over(&BASE).unwrap_err();
        assert!(e.contains("unknown field `y`"), "{e}");
        let e = partial(r#"{"inner": {"a": "fast"}}"#).over(&BASE).unwrap_err();
        assert!(e.starts_with("field `inner.a`"), "{e}");
        let e = partial(r#"{"inner": [1, 2]}"#).over(&BASE).unwrap_err();
        assert!(e.starts_with("field `inner`"), "an array is not the object the schema says: {e}");
    }

    #[test]
    fn the_schema_is_the_types_with_nothing_required_but_the_requests_own() {
        let own = utoipa::openapi::schema::ObjectBuilder::new().schema_type(utoipa::openapi::Type::Integer);
        let RefOr::T(Schema::Object(o)) = Partial::<Outer>::schema("what", vec![("id", own.into())]) else {
            panic!("not an object")
        };
        assert_eq!(o.required, vec!["id".to_string()]);
        let names: Vec<&String> = o.properties.keys().collect();
        assert_eq!(names, ["id", "inner", "t", "x"]);
        assert_eq!(o.description.as_deref(), Some("what"));
        let RefOr::T(Schema::Object(o)) = Partial::<Outer>::schema_of_part::<Inner>("part") else { panic!() };
        assert!(o.properties.is_empty(), "Outer and Inner share no field names");
    }
}
