//! JSON as jobs take and store it: strict parsing (no duplicate keys), field lists read off
//! the structs they describe, errors that name the field, and the flat form of a stored spec.

use serde::de::DeserializeOwned;
use serde::Deserialize;
use serde_json::{Map, Value};

use crate::engine::params::ParamError;

/// Parse JSON text, refusing duplicate keys in any object (serde_json would keep the last one
/// silently, so `{"kind":"train",...,"kind":"evaluate"}` would queue an evaluation).
pub fn strict_json(text: &[u8]) -> Result<Value, serde_json::Error> {
    use serde::de::{self, Deserializer, MapAccess, SeqAccess, Visitor};

    struct Strict(Value);
    struct StrictVisitor;

    impl<'de> Deserialize<'de> for Strict {
        fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            d.deserialize_any(StrictVisitor).map(Strict)
        }
    }

    impl<'de> Visitor<'de> for StrictVisitor {
        type Value = Value;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a JSON value")
        }
        fn visit_bool<E>(self, v: bool) -> Result<Value, E> {
            Ok(Value::Bool(v))
        }
        fn visit_i64<E>(self, v: i64) -> Result<Value, E> {
            Ok(v.into())
        }
        fn visit_u64<E>(self, v: u64) -> Result<Value, E> {
            Ok(v.into())
        }
        fn visit_f64<E: de::Error>(self, v: f64) -> Result<Value, E> {
            serde_json::Number::from_f64(v).map(Value::Number).ok_or_else(|| E::custom("a number must be finite"))
        }
        fn visit_str<E>(self, v: &str) -> Result<Value, E> {
            Ok(Value::String(v.to_string()))
        }
        fn visit_string<E>(self, v: String) -> Result<Value, E> {
            Ok(Value::String(v))
        }
        fn visit_unit<E>(self) -> Result<Value, E> {
            Ok(Value::Null)
        }
        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Value, A::Error> {
            let mut items = Vec::new();
            while let Some(Strict(v)) = seq.next_element()? {
                items.push(v);
            }
            Ok(Value::Array(items))
        }
        fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Value, A::Error> {
            let mut object = Map::new();
            while let Some(key) = map.next_key::<String>()? {
                if object.contains_key(&key) {
                    let shown: String = key.chars().take(64).collect();
                    return Err(de::Error::custom(format!("duplicate key '{shown}'")));
                }
                let Strict(value) = map.next_value()?;
                object.insert(key, value);
            }
            Ok(Value::Object(object))
        }
    }

    serde_json::from_slice::<Strict>(text).map(|s| s.0)
}

/// The field names of a struct that derives `Deserialize`, as serde knows them, so that a
/// list of a struct's fields is read off the struct and cannot drift from it. (The derived
/// code hands its field list to `deserialize_struct`; this deserializer keeps it and stops.)
pub fn serde_fields<T: DeserializeOwned>() -> &'static [&'static str] {
    use serde::de::{self, Deserializer, Visitor};

    struct FieldNames<'a>(&'a mut &'static [&'static str]);

    impl<'de> Deserializer<'de> for FieldNames<'_> {
        type Error = de::value::Error;

        fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, Self::Error> {
            Err(de::Error::custom("not a struct"))
        }

        fn deserialize_struct<V: Visitor<'de>>(
            self,
            _name: &'static str,
            fields: &'static [&'static str],
            _: V,
        ) -> Result<V::Value, Self::Error> {
            *self.0 = fields;
            Err(de::Error::custom("field names read"))
        }

        serde::forward_to_deserialize_any! {
            bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes byte_buf
            option unit unit_struct newtype_struct seq tuple tuple_struct map enum identifier
            ignored_any
        }
    }

    let mut fields: &'static [&'static str] = &[];
    let _ = T::deserialize(FieldNames(&mut fields));
    fields
}

/// Refuse keys that are in none of the `allowed` lists.
pub fn reject_unknown_keys(object: &Map<String, Value>, allowed: &[&[&str]]) -> Result<(), ParamError> {
    match object.keys().find(|key| !allowed.iter().any(|list| list.contains(&key.as_str()))) {
        Some(key) => Err(ParamError::new(key.clone(), format!("unknown field '{key}'"))),
        None => Ok(()),
    }
}

/// Deserialize an object whose keys were already checked, naming the field of a type error.
pub fn from_json<T: DeserializeOwned>(value: Value) -> Result<T, ParamError> {
    serde_path_to_error::deserialize(value).map_err(|e| {
        let path = e.path().to_string();
        let field = path.split(['.', '[']).next().unwrap_or("").to_string();
        let field = if field.is_empty() || field == "?" { "params".to_string() } else { field };
        ParamError::new(field, e.inner().to_string())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn duplicate_keys_are_refused_at_any_depth() {
        assert!(strict_json(br#"{"kind":"train","params":{"seed":1},"kind":"evaluate"}"#).is_err());
        assert!(strict_json(br#"{"params":{"seed":1,"seed":2}}"#)
            .unwrap_err()
            .to_string()
            .contains("duplicate key 'seed'"));
        assert!(strict_json(br#"[{"a":1},{"a":2}]"#).is_ok());
        let v = strict_json(br#"{"a":[1,2.5,"x",null,true,{"b":-3}]}"#).unwrap();
        assert_eq!(v, serde_json::json!({"a":[1,2.5,"x",null,true,{"b":-3}]}));
    }
}
