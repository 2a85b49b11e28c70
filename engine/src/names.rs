//! Named enums written once: [`named_enum!`] gives a fieldless enum its names (the API's, the
//! command line's, the store's and serde's are the same string), `ALL`, `as_str`, `Display`,
//! `FromStr` (with aliases, for the command line) and serde (the names alone), from one list.

/// `a, b or c`: the names a value may take, for an error message.
pub fn one_of(names: &[&str]) -> String {
    match names {
        [] => String::new(),
        [one] => (*one).to_string(),
        [init @ .., last] => format!("{} or {last}", init.join(", ")),
    }
}

/// `named_enum!(Outcome, "outcome", { Captured => "captured", Reached => "reached" | "arrived" })`
/// names the variants of an enum declared beside it; `"outcome"` is what an error calls it.
/// Aliases parse but never print.
#[macro_export]
macro_rules! named_enum {
    ($ty:ident, $what:literal, { $($variant:ident => $name:literal $(| $alias:literal)*),+ $(,)? }) => {
        impl $ty {
            /// Every value, in declaration order.
            pub const ALL: [$ty; [$($name),+].len()] = [$($ty::$variant),+];

            /// Its name.
            pub const fn as_str(self) -> &'static str {
                match self {
                    $($ty::$variant => $name,)+
                }
            }
        }

        impl ::std::fmt::Display for $ty {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.write_str(self.as_str())
            }
        }

        impl ::std::str::FromStr for $ty {
            type Err = String;
            fn from_str(s: &str) -> Result<Self, String> {
                match s {
                    $($name $(| $alias)* => Ok($ty::$variant),)+
                    _ => Err(format!(
                        "unknown {} '{}' (expected {})",
                        $what,
                        s,
                        $crate::names::one_of(&[$($name),+])
                    )),
                }
            }
        }

        impl ::serde::Serialize for $ty {
            fn serialize<S: ::serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
                serializer.serialize_str(self.as_str())
            }
        }

        impl<'de> ::serde::Deserialize<'de> for $ty {
            fn deserialize<D: ::serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
                // Stored and submitted values take the names alone, never the aliases.
                let name = <::std::borrow::Cow<'de, str> as ::serde::Deserialize>::deserialize(deserializer)?;
                match $ty::ALL.into_iter().find(|v| v.as_str() == name) {
                    Some(value) => Ok(value),
                    None => Err(<D::Error as ::serde::de::Error>::custom(format!(
                        "unknown {} '{}' (expected {})",
                        $what,
                        name,
                        $crate::names::one_of(&[$($name),+])
                    ))),
                }
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use super::one_of;

    #[derive(Clone, Copy, Debug, PartialEq)]
    enum Law {
        Relay,
        AllPursue,
    }
    named_enum!(Law, "pursuit policy", { Relay => "relay" | "p1", AllPursue => "all_pursue" });

    #[test]
    fn a_named_enum_prints_parses_and_serializes_by_its_one_list() {
        assert_eq!(Law::ALL, [Law::Relay, Law::AllPursue]);
        assert_eq!(Law::AllPursue.to_string(), "all_pursue");
        assert_eq!("p1".parse::<Law>(), Ok(Law::Relay));
        assert_eq!("x".parse::<Law>().unwrap_err(), "unknown pursuit policy 'x' (expected relay or all_pursue)");
        assert_eq!(serde_json::to_string(&Law::AllPursue).unwrap(), "\"all_pursue\"");
        assert_eq!(serde_json::from_str::<Law>("\"relay\"").unwrap(), Law::Relay);
        let e = serde_json::from_str::<Law>("\"p1\"").unwrap_err().to_string();
        assert!(e.contains("unknown pursuit policy 'p1'"), "{e}");
        assert_eq!(one_of(&["a", "b", "c"]), "a, b or c");
    }
}
