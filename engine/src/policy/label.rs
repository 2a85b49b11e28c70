//! How results name a method's column: a method, or the M-1 of a named learner (`m1:NAME`).
//! Parsed once from the text a study stores; read for colours, markers and labels alike.

use super::{Marker, Method};

/// Colours of learners beyond the paper (`m1:NAME`), chosen by their name; none is a method's.
const LEARNER_COLOURS: [[u8; 3]; 6] =
    [[118, 42, 131], [230, 97, 1], [1, 133, 113], [140, 81, 10], [197, 27, 125], [90, 174, 97]];

/// A method label: `m2` (a method) or `m1:NAME` (the M-1 of learner NAME).
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum MethodLabel {
    Method(Method),
    Learner(String),
}

impl MethodLabel {
    /// The label of `method` as learner `learner` plays it (only M-1 has learners).
    pub fn of(method: Method, learner: Option<&str>) -> Self {
        match (method, learner) {
            (Method::M1, Some(name)) => MethodLabel::Learner(name.to_string()),
            _ => MethodLabel::Method(method),
        }
    }

    /// Read a label in either spelling: `m1`, `M-1`, `m1:NAME`, `M-1:NAME`, `m2`, ...; None
    /// for anything else.
    pub fn parse(label: &str) -> Option<Self> {
        match label.split_once(':') {
            Some((method, name)) => {
                (method.parse::<Method>().ok()? == Method::M1).then(|| MethodLabel::Learner(name.to_string()))
            }
            None => label.parse().ok().map(MethodLabel::Method),
        }
    }

    /// The method it plays.
    pub fn method(&self) -> Method {
        match self {
            MethodLabel::Method(m) => *m,
            MethodLabel::Learner(_) => Method::M1,
        }
    }

    /// As people read it: `M-2`, `M-1:NAME`.
    pub fn display(&self) -> String {
        match self {
            MethodLabel::Method(m) => m.label().to_string(),
            MethodLabel::Learner(name) => format!("{}:{name}", Method::M1.label()),
        }
    }

    /// Its colour in every picture and page: a method's own, a learner's from its name
    /// (FNV-1a), so it holds across studies that name the same learner.
    pub fn colour(&self) -> [u8; 3] {
        match self {
            MethodLabel::Method(m) => m.info().colour,
            MethodLabel::Learner(name) => learner_colour(name),
        }
    }

    pub fn marker(&self) -> Marker {
        match self {
            MethodLabel::Method(m) => m.info().marker,
            MethodLabel::Learner(_) => Marker::Cross,
        }
    }
}

/// The colour of a learner (or of any text that names no method), from its name.
pub fn learner_colour(name: &str) -> [u8; 3] {
    let hash = name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3));
    LEARNER_COLOURS[(hash % LEARNER_COLOURS.len() as u64) as usize]
}

impl std::fmt::Display for MethodLabel {
    /// The API's form: `m2`, `m1:NAME`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MethodLabel::Method(m) => f.write_str(m.as_str()),
            MethodLabel::Learner(name) => write!(f, "{}:{name}", Method::M1.as_str()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_read_back_in_either_spelling() {
        for text in ["m2", "M-2"] {
            assert_eq!(MethodLabel::parse(text), Some(MethodLabel::Method(Method::M2)));
        }
        let learner = MethodLabel::parse("M-1:mlp").unwrap();
        assert_eq!(learner, MethodLabel::of(Method::M1, Some("mlp")));
        assert_eq!(
            (learner.to_string(), learner.display(), learner.method()),
            ("m1:mlp".into(), "M-1:mlp".into(), Method::M1)
        );
        assert_eq!(MethodLabel::of(Method::M2, Some("mlp")), MethodLabel::Method(Method::M2));
        assert_eq!(MethodLabel::parse("m2:mlp"), None);
        assert_eq!(MethodLabel::parse("m9"), None);
        assert_eq!(learner.marker(), Marker::Cross);
        for m in Method::ALL {
            assert!(!LEARNER_COLOURS.contains(&m.info().colour), "{m} shares a learner's colour");
        }
    }
}
