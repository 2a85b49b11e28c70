//! How results name a method's column: a method, the M-1 of a named learner (`m1:NAME`), or
//! a named ONNX evader (`policy:NAME`).
//! Parsed once from the text a study stores; read for colours, markers and labels alike.

use super::{Marker, Method};

/// Colours of what a study names beside the paper's methods (learners `m1:NAME`, ONNX
/// evaders `policy:NAME`), handed out in a fixed order by [`Palette`]; none is a method's or
/// a compared run's.
pub const NAMED_COLOURS: [[u8; 3]; 12] = [
    [118, 42, 131],
    [230, 97, 1],
    [1, 133, 113],
    [140, 81, 10],
    [197, 27, 125],
    [90, 174, 97],
    [51, 34, 136],
    [153, 153, 51],
    [204, 102, 119],
    [221, 170, 51],
    [136, 34, 85],
    [99, 110, 150],
];

/// Markers of the named, in the same order; none is a method's.
pub const NAMED_MARKERS: [Marker; 3] = [Marker::Cross, Marker::Plus, Marker::TriangleDown];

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

    /// Its colour drawn alone: a method's own; a learner or policy as the first of a
    /// [`Palette`] (where several are drawn together, their palette decides).
    pub fn colour(&self) -> [u8; 3] {
        Palette::new([self]).colour(self)
    }

    /// Its marker drawn alone (see [`MethodLabel::colour`]).
    pub fn marker(&self) -> Marker {
        Palette::new([self]).marker(self)
    }
}

/// The colours and markers of labels drawn together (a study's methods, learners and
/// policies, on its page and in every picture of it): a method keeps its own; the named take
/// [`NAMED_COLOURS`] and [`NAMED_MARKERS`] in turn, learners in name order, then policies in
/// name order. So no two of a study share a colour (up to 12 named) or both colour and marker
/// (up to 36), and each keeps its colour whichever subset of them a picture shows.
#[derive(Clone, Debug, Default)]
pub struct Palette {
    named: Vec<MethodLabel>,
}

impl Palette {
    /// The palette of every label in `labels` (any order, repeats allowed).
    pub fn new<'a>(labels: impl IntoIterator<Item = &'a MethodLabel>) -> Self {
        let mut named: Vec<MethodLabel> =
            labels.into_iter().filter(|l| !matches!(l, MethodLabel::Method(_))).cloned().collect();
        // The derived order puts learners before policies, each by name.
        named.sort();
        named.dedup();
        Self { named }
    }

    /// The palette of labels in their text form; text that is no label is coloured as a
    /// learner of that name.
    pub fn of_texts<'a>(labels: impl IntoIterator<Item = &'a str>) -> Self {
        let labels: Vec<MethodLabel> = labels.into_iter().map(Self::read).collect();
        Self::new(&labels)
    }

    fn read(text: &str) -> MethodLabel {
        MethodLabel::parse(text).unwrap_or_else(|| MethodLabel::Learner(text.to_string()))
    }

    /// Where the named `label` comes in the palette (one it was not made with comes after
    /// all it was).
    fn place(&self, label: &MethodLabel) -> usize {
        self.named.binary_search(label).unwrap_or(self.named.len())
    }

    pub fn colour(&self, label: &MethodLabel) -> [u8; 3] {
        match label {
            MethodLabel::Method(m) => m.info().colour,
            named => NAMED_COLOURS[self.place(named) % NAMED_COLOURS.len()],
        }
    }

    /// The marker: a method's own; the named cycle through [`NAMED_MARKERS`], shifted each
    /// time the colours come round again, so a colour does not come back with its marker.
    pub fn marker(&self, label: &MethodLabel) -> Marker {
        match label {
            MethodLabel::Method(m) => m.info().marker,
            named => {
                let i = self.place(named);
                NAMED_MARKERS[(i + i / NAMED_COLOURS.len()) % NAMED_MARKERS.len()]
            }
        }
    }

    /// [`Palette::colour`] of a label's text (see [`Palette::of_texts`]).
    pub fn colour_of(&self, text: &str) -> [u8; 3] {
        self.colour(&Self::read(text))
    }

    /// [`Palette::marker`] of a label's text.
    pub fn marker_of(&self, text: &str) -> Marker {
        self.marker(&Self::read(text))
    }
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
            assert!(!NAMED_COLOURS.contains(&m.info().colour), "{m} shares a named colour");
            assert!(!NAMED_MARKERS.contains(&m.info().marker), "{m} shares a named marker");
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
            ("policy:ppo-7".into(), "Policy:ppo-7".into(), Method::Policy, NAMED_MARKERS[0])
        );
        assert_eq!(MethodLabel::parse("policy"), Some(MethodLabel::Method(Method::Policy)));
        assert!(NAMED_COLOURS.contains(&policy.colour()));
    }

    #[test]
    fn a_palette_gives_every_named_label_its_own_colour_in_a_fixed_order() {
        let mut labels: Vec<MethodLabel> = (0..10).map(|i| MethodLabel::Learner(format!("net-{i}"))).collect();
        labels.extend(["ppo", "dqn"].map(|n| MethodLabel::Policy(n.into())));
        labels.push(MethodLabel::Method(Method::M2));
        let palette = Palette::new(labels.iter().rev());
        let colours: std::collections::BTreeSet<[u8; 3]> = labels.iter().map(|l| palette.colour(l)).collect();
        assert_eq!(colours.len(), labels.len(), "ten learners, two policies and M-2 share no colour");
        // Learners by name first, then policies by name, whatever order they came in.
        assert_eq!(palette.colour(&labels[0]), NAMED_COLOURS[0]);
        assert_eq!(palette.colour(&MethodLabel::Policy("dqn".into())), NAMED_COLOURS[10]);
        assert_eq!(palette.marker(&labels[1]), NAMED_MARKERS[1]);
        assert_eq!(palette.colour(&labels[12]), Method::M2.info().colour);
        // Past the colours, the pairs of colour and marker stay apart.
        let many: Vec<MethodLabel> = (0..36).map(|i| MethodLabel::Learner(format!("l{i:02}"))).collect();
        let palette = Palette::new(&many);
        let pairs: std::collections::BTreeSet<([u8; 3], Marker)> =
            many.iter().map(|l| (palette.colour(l), palette.marker(l))).collect();
        assert_eq!(pairs.len(), many.len());
        assert_eq!(Palette::of_texts(["m1:b", "m1:a", "m3"]).colour_of("m1:b"), NAMED_COLOURS[1]);
    }
}
