//! How results name a method's column: a method, the M-1 of a named learner (`m1:NAME`), or
//! a named ONNX evader (`policy:NAME`).
//! Parsed once from the text a study stores; read for colours, markers and labels alike.

use super::{Marker, Method};

/// Colours of learners beyond the paper (`m1:NAME`), chosen by their name; none is a method's.
const LEARNER_COLOURS: [[u8; 3]; 6] =
    [[118, 42, 131], [230, 97, 1], [1, 133, 113], [140, 81, 10], [197, 27, 125], [90, 174, 97]];

/// Colours of named ONNX evaders (`policy:NAME`), chosen by their name; none is a method's or
/// a learner's.
const POLICY_COLOURS: [[u8; 3]; 6] =
    [[0, 109, 44], [166, 54, 3], [84, 39, 143], [0, 90, 120], [153, 52, 4], [206, 18, 86]];

/// A method label: `m2` (a method), `m1:NAME` (the M-1 of learner NAME) or `policy:NAME` (the
/// ONNX evader NAME).
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum MethodLabel {
    Method(Method),
    Learner(String),
    Policy(String),
}

impl MethodLabel {
    /// The label of `method` as learner `learner` plays it (only M-1 has learners).
    pub fn of(method: Method, learner: Option<&str>) -> Self {
        match (method, learner) {
            (Method::M1, Some(name)) => MethodLabel::Learner(name.to_string()),
            _ => MethodLabel::Method(method),
        }
    }

    /// Read a label in either spelling: `m1`, `M-1`, `m1:NAME`, `M-1:NAME`, `m2`, ...,
    /// `policy:NAME`, `Policy:NAME`; None for anything else.
    pub fn parse(label: &str) -> Option<Self> {
        match label.split_once(':') {
            Some((method, name)) => match method.parse::<Method>().ok()? {
                Method::M1 => Some(MethodLabel::Learner(name.to_string())),
                Method::Policy => Some(MethodLabel::Policy(name.to_string())),
                _ => None,
            },
            None => label.parse().ok().map(MethodLabel::Method),
        }
    }

    /// The method it plays.
    pub fn method(&self) -> Method {
        match self {
            MethodLabel::Method(m) => *m,
            MethodLabel::Learner(_) => Method::M1,
            MethodLabel::Policy(_) => Method::Policy,
        }
    }

    /// As people read it: `M-2`, `M-1:NAME`.
    pub fn display(&self) -> String {
        match self {
            MethodLabel::Method(m) => m.label().to_string(),
            MethodLabel::Learner(name) => format!("{}:{name}", Method::M1.label()),
            MethodLabel::Policy(name) => format!("{}:{name}", Method::Policy.label()),
        }
    }

    /// Its colour in every picture and page: a method's own, a learner's from its name
    /// (FNV-1a), so it holds across studies that name the same learner.
    pub fn colour(&self) -> [u8; 3] {
        match self {
            MethodLabel::Method(m) => m.info().colour,
            MethodLabel::Learner(name) => learner_colour(name),
            MethodLabel::Policy(name) => POLICY_COLOURS[name_hash(name, POLICY_COLOURS.len())],
        }
    }

    pub fn marker(&self) -> Marker {
        match self {
            MethodLabel::Method(m) => m.info().marker,
            MethodLabel::Learner(_) | MethodLabel::Policy(_) => Marker::Cross,
        }
    }
}

/// The colour of a learner (or of any text that names no method), from its name.
pub fn learner_colour(name: &str) -> [u8; 3] {
    LEARNER_COLOURS[name_hash(name, LEARNER_COLOURS.len())]
}

/// FNV-1a of `name`, reduced to `0..n`: the same name gets the same colour in every study.
fn name_hash(name: &str, n: usize) -> usize {
    let hash = name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3));
    (hash % n as u64) as usize
}

impl std::fmt::Display for MethodLabel {
    /// The API's form: `m2`, `m1:NAME`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MethodLabel::Method(m) => f.write_str(m.as_str()),
            MethodLabel::Learner(name) => write!(f, "{}:{name}", Method::M1.as_str()),
            MethodLabel::Policy(name) => write!(f, "{}:{name}", Method::Policy.as_str()),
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
            assert!(!POLICY_COLOURS.contains(&m.info().colour), "{m} shares a policy's colour");
        }
    }

    #[test]
    fn policies_have_labels_and_colours_of_their_own() {
        for text in ["policy:ppo-7", "Policy:ppo-7"] {
            assert_eq!(MethodLabel::parse(text), Some(MethodLabel::Policy("ppo-7".into())));
        }
        let policy = MethodLabel::Policy("ppo-7".into());
        assert_eq!(
            (policy.to_string(), policy.display(), policy.method(), policy.marker()),
            ("policy:ppo-7".into(), "Policy:ppo-7".into(), Method::Policy, Marker::Cross)
        );
        assert_eq!(MethodLabel::parse("policy"), Some(MethodLabel::Method(Method::Policy)));
        assert!(POLICY_COLOURS.iter().all(|c| !LEARNER_COLOURS.contains(c)), "policies and learners apart");
        // The same name, the same colour; the palette is used beyond one colour.
        assert_eq!(policy.colour(), MethodLabel::Policy("ppo-7".into()).colour());
        let colours: std::collections::BTreeSet<[u8; 3]> =
            (0..40).map(|i| MethodLabel::Policy(format!("p{i}")).colour()).collect();
        assert!(colours.len() > 3 && colours.iter().all(|c| POLICY_COLOURS.contains(c)), "{colours:?}");
    }
}
