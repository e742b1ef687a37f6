//! Reading a parsed JSON value into a type as its JSON Schema says, not as
//! serde's derive allows.
//!
//! A derived `Deserialize` for a struct also accepts a JSON *array*, its
//! fields by position: `"wheels": [90, 105, 60]` reads as the struct, and
//! with `#[serde(default)]` even `"motors": []` does — all defaults. The
//! OpenAPI document (and every client generated from it) says such a field
//! is an object, so the API must refuse the array (schemathesis found the
//! `[]` case). `serde_json::Value`'s own deserializer cannot be told so;
//! [`Strict`] walks the value the same way but refuses anything but an
//! object where a struct is asked for, at every depth, and it refuses an
//! array longer than the tuple that reads it.

use serde::de::{self, DeserializeOwned, DeserializeSeed, Error as _, IntoDeserializer, Unexpected, Visitor};
use serde_json::{Error, Map, Value};

/// Reads `value` as `T`, each error carrying the path of the field at fault.
pub fn from_value<T: DeserializeOwned>(value: &Value) -> Result<T, serde_path_to_error::Error<Error>> {
    serde_path_to_error::deserialize(Strict(value))
}

/// An error of [`from_value`] in the API's words: `field `a.b`: …`, or the
/// bare message when the value as a whole is at fault.
pub fn field_message(e: serde_path_to_error::Error<Error>) -> String {
    let path = e.path().to_string();
    match path.as_str() {
        "." => e.into_inner().to_string(),
        _ => format!("field `{path}`: {}", e.into_inner()),
    }
}

/// A borrowed JSON value as a deserializer that keeps to the schema's shapes.
#[derive(Clone, Copy)]
pub struct Strict<'a>(pub &'a Value);

fn unexpected(v: &Value) -> Unexpected<'_> {
    match v {
        Value::Null => Unexpected::Unit,
        Value::Bool(b) => Unexpected::Bool(*b),
        Value::Number(n) => match (n.as_u64(), n.as_i64(), n.as_f64()) {
            (Some(u), _, _) => Unexpected::Unsigned(u),
            (_, Some(i), _) => Unexpected::Signed(i),
            (_, _, f) => Unexpected::Float(f.unwrap_or(f64::NAN)),
        },
        Value::String(s) => Unexpected::Str(s),
        Value::Array(_) => Unexpected::Seq,
        Value::Object(_) => Unexpected::Map,
    }
}

fn visit_array<'a, V: Visitor<'a>>(a: &'a [Value], visitor: V) -> Result<V::Value, Error> {
    let mut seq = Seq(a.iter());
    let out = visitor.visit_seq(&mut seq)?;
    match seq.0.len() {
        0 => Ok(out),
        _ => Err(Error::invalid_length(a.len(), &"fewer elements in the array")),
    }
}

fn visit_object<'a, V: Visitor<'a>>(m: &'a Map<String, Value>, visitor: V) -> Result<V::Value, Error> {
    visitor.visit_map(Fields { iter: m.iter(), value: None })
}

impl<'a> de::Deserializer<'a> for Strict<'a> {
    type Error = Error;

    fn deserialize_any<V: Visitor<'a>>(self, visitor: V) -> Result<V::Value, Error> {
        match self.0 {
            Value::Null => visitor.visit_unit(),
            Value::Bool(b) => visitor.visit_bool(*b),
            Value::Number(n) => de::Deserializer::deserialize_any(n, visitor),
            Value::String(s) => visitor.visit_borrowed_str(s),
            Value::Array(a) => visit_array(a, visitor),
            Value::Object(m) => visit_object(m, visitor),
        }
    }

    fn deserialize_option<V: Visitor<'a>>(self, visitor: V) -> Result<V::Value, Error> {
        match self.0 {
            Value::Null => visitor.visit_none(),
            _ => visitor.visit_some(self),
        }
    }

    /// The one difference from `serde_json::Value`: a struct is an object.
    fn deserialize_struct<V: Visitor<'a>>(
        self,
        _name: &'static str,
        _fields: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, Error> {
        match self.0 {
            Value::Object(m) => visit_object(m, visitor),
            other => Err(Error::invalid_type(unexpected(other), &"a JSON object")),
        }
    }

    fn deserialize_enum<V: Visitor<'a>>(
        self,
        _name: &'static str,
        _variants: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, Error> {
        match self.0 {
            Value::String(s) => visitor.visit_enum(s.as_str().into_deserializer()),
            Value::Object(m) if m.len() == 1 => {
                let (k, v) = m.iter().next().expect("one entry");
                visitor.visit_enum(Variant { name: k, value: v })
            }
            other => Err(Error::invalid_type(unexpected(other), &"a string or an object of one key")),
        }
    }

    fn deserialize_newtype_struct<V: Visitor<'a>>(
        self,
        _name: &'static str,
        visitor: V,
    ) -> Result<V::Value, Error> {
        visitor.visit_newtype_struct(self)
    }

    fn deserialize_ignored_any<V: Visitor<'a>>(self, visitor: V) -> Result<V::Value, Error> {
        visitor.visit_unit()
    }

    serde::forward_to_deserialize_any! {
        <V: Visitor<'a>>
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string
        bytes byte_buf unit unit_struct seq tuple tuple_struct map identifier
    }
}

struct Seq<'a>(std::slice::Iter<'a, Value>);

impl<'a> de::SeqAccess<'a> for Seq<'a> {
    type Error = Error;

    fn next_element_seed<T: DeserializeSeed<'a>>(&mut self, seed: T) -> Result<Option<T::Value>, Error> {
        self.0.next().map(|v| seed.deserialize(Strict(v))).transpose()
    }

    fn size_hint(&self) -> Option<usize> {
        Some(self.0.len())
    }
}

struct Fields<'a> {
    iter: serde_json::map::Iter<'a>,
    value: Option<&'a Value>,
}

impl<'a> de::MapAccess<'a> for Fields<'a> {
    type Error = Error;

    fn next_key_seed<K: DeserializeSeed<'a>>(&mut self, seed: K) -> Result<Option<K::Value>, Error> {
        let Some((k, v)) = self.iter.next() else { return Ok(None) };
        self.value = Some(v);
        seed.deserialize(de::value::BorrowedStrDeserializer::new(k)).map(Some)
    }

    fn next_value_seed<V: DeserializeSeed<'a>>(&mut self, seed: V) -> Result<V::Value, Error> {
        let v = self.value.take().ok_or_else(|| Error::custom("a value asked for before its key"))?;
        seed.deserialize(Strict(v))
    }

    fn size_hint(&self) -> Option<usize> {
        Some(self.iter.len())
    }
}

/// An externally tagged variant, `{"name": value}`.
struct Variant<'a> {
    name: &'a str,
    value: &'a Value,
}

impl<'a> de::EnumAccess<'a> for Variant<'a> {
    type Error = Error;
    type Variant = Strict<'a>;

    fn variant_seed<V: DeserializeSeed<'a>>(self, seed: V) -> Result<(V::Value, Strict<'a>), Error> {
        let name = seed.deserialize(de::value::BorrowedStrDeserializer::new(self.name))?;
        Ok((name, Strict(self.value)))
    }
}

impl<'a> de::VariantAccess<'a> for Strict<'a> {
    type Error = Error;

    fn unit_variant(self) -> Result<(), Error> {
        match self.0 {
            Value::Null => Ok(()),
            other => Err(Error::invalid_type(unexpected(other), &"null for a unit variant")),
        }
    }

    fn newtype_variant_seed<T: DeserializeSeed<'a>>(self, seed: T) -> Result<T::Value, Error> {
        seed.deserialize(self)
    }

    fn tuple_variant<V: Visitor<'a>>(self, _len: usize, visitor: V) -> Result<V::Value, Error> {
        de::Deserializer::deserialize_seq(self, visitor)
    }

    fn struct_variant<V: Visitor<'a>>(
        self,
        fields: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, Error> {
        de::Deserializer::deserialize_struct(self, "", fields, visitor)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;
    use serde_json::json;

    #[derive(Debug, Default, PartialEq, Deserialize)]
    #[serde(default, deny_unknown_fields)]
    struct Wiring {
        channel: u8,
        inverted: bool,
    }

    #[derive(Debug, PartialEq, Deserialize)]
    #[serde(rename_all = "snake_case")]
    enum Mode {
        Lag,
        Scaled(f64),
        Pair { a: u8 },
    }

    #[derive(Debug, PartialEq, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Body {
        wiring: Wiring,
        points: Vec<(f64, f64)>,
        note: Option<String>,
        mode: Mode,
    }

    fn read<T: DeserializeOwned>(v: Value) -> Result<T, String> {
        from_value(&v).map_err(|e| format!("{}: {}", e.path(), e.inner()))
    }

    #[test]
    fn a_struct_is_read_from_an_object_only_at_any_depth() {
        let ok = json!({"wiring": {"channel": 2}, "points": [[0, 1.5]], "note": null, "mode": "lag"});
        let b: Body = read(ok).unwrap();
        assert_eq!(b.wiring, Wiring { channel: 2, inverted: false });
        assert_eq!(b.points, vec![(0.0, 1.5)]);
        assert_eq!((b.note, b.mode), (None, Mode::Lag));

        // What serde_json's own Value accepts and the schema does not.
        let empty = json!({"wiring": [], "points": [], "note": null, "mode": "lag"});
        assert!(serde_json::from_value::<Body>(empty.clone()).is_ok(), "serde_json takes [] as the struct");
        let e = read::<Body>(empty).unwrap_err();
        assert!(e.starts_with("wiring: invalid type: sequence"), "{e}");
        let positional = json!({"wiring": {}, "points": [], "note": null, "mode": {"pair": [3]}});
        let e = read::<Body>(positional).unwrap_err();
        assert!(e.contains("invalid type: sequence"), "{e}");
        let nested = json!([{"channel": 1}, [1, true]]);
        let e = read::<Vec<Wiring>>(nested).unwrap_err();
        assert!(e.starts_with("[1]: invalid type: sequence"), "{e}");
    }

    #[test]
    fn the_rest_reads_as_serde_json_reads_it() {
        let b: Body =
            read(json!({"wiring": {}, "points": [], "note": "hi", "mode": {"scaled": 0.5}})).unwrap();
        assert_eq!((b.note.as_deref(), b.mode), (Some("hi"), Mode::Scaled(0.5)));
        let b: Body =
            read(json!({"wiring": {}, "points": [], "note": null, "mode": {"pair": {"a": 3}}})).unwrap();
        assert_eq!(b.mode, Mode::Pair { a: 3 });
        assert!(
            read::<Body>(json!({"wiring": {}, "points": [[1, 2, 3]], "note": null, "mode": "lag"})).is_err()
        );
        assert!(read::<Wiring>(json!({"channel": 300})).unwrap_err().starts_with("channel: invalid value"));
        assert!(read::<Wiring>(json!({"x": 1})).unwrap_err().contains("unknown field `x`"));
        assert!(read::<Mode>(json!("fast")).unwrap_err().contains("unknown variant `fast`"));
        assert_eq!(read::<serde_json::Map<String, Value>>(json!({"k": [1]})).unwrap()["k"], json!([1]));
    }
}
