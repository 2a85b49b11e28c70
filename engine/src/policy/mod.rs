//! Evader policies behind one interface: each method builds its stage game, solves it and
//! samples the evader's action from its equilibrium strategy.

mod label;
pub mod m1;
pub mod m2;
pub mod m3;
#[cfg(feature = "onnx")]
pub mod onnx;
#[cfg(feature = "onnx")]
pub mod onnx_build;
pub mod seek;

pub use label::{MethodLabel, Palette, NAMED_COLOURS, NAMED_MARKERS};

use serde::{Deserialize, Serialize};

use super::dynamics::GameState;
use super::geometry::Vec2;
use super::params::{Game, ParamError};
use super::q::QModel;
use super::rng::EngineRng;

/// A marker shape, so a method's line stays apart where colours do not (print, colour
/// blindness).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Marker {
    Circle,
    Square,
    Triangle,
    Diamond,
    Cross,
    Plus,
    TriangleDown,
    Star,
}

/// Makes a method's policy, given the learned weights where it needs them.
type NewPolicy = fn(Option<&QModel>) -> Result<Box<dyn EvaderPolicy>, ParamError>;

/// An evader trained outside the engine (an ONNX network, `onnx.rs`), which plays as
/// [`Method::Policy`]: read once and shared read-only by every thread of an evaluation, each
/// playing a policy of its own over it.
pub trait ExternalEvader: Send + Sync + std::fmt::Debug {
    /// The pursuers of the games it plays (its observation's size).
    fn pursuers(&self) -> usize;
    /// A fresh policy of it.
    fn policy(&self) -> Box<dyn EvaderPolicy>;
}

/// Everything about a method but its play: how the API names it, how people read it, whether
/// it needs learned weights, how every picture and page draws it, and the policy it plays.
/// The engine draws nothing; the colour and marker are data that the charts and pages read,
/// so that a method looks the same everywhere.
#[derive(Debug)]
pub struct MethodInfo {
    pub method: Method,
    /// The name in the API, the command line, the store and every CSV column.
    pub name: &'static str,
    /// The paper's label.
    pub label: &'static str,
    pub needs_weights: bool,
    /// sRGB, distinct in hue and in greyscale lightness from the others.
    pub colour: [u8; 3],
    pub marker: Marker,
    /// A fresh policy; given the learned weights when [`MethodInfo::needs_weights`].
    new_policy: NewPolicy,
}

/// Declares [`Method`] and [`METHODS`] from one row per method, so that adding a method is a
/// file of its own (its policy) and a row here.
macro_rules! methods {
    ($($(#[$doc:meta])* $variant:ident => { name: $name:literal, label: $label:literal, needs_weights: $weights:expr,
        colour: $colour:expr, marker: $marker:ident, policy: $policy:expr $(,)? }),+ $(,)?) => {
        /// A named evader method.
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum Method {
            $($(#[$doc])* $variant,)+
        }

        /// Every method's row, in the order of [`Method::ALL`].
        pub static METHODS: [MethodInfo; [$($name),+].len()] = [$(MethodInfo {
            method: Method::$variant,
            name: $name,
            label: $label,
            needs_weights: $weights,
            colour: $colour,
            marker: Marker::$marker,
            new_policy: $policy,
        }),+];

        impl Method {
            pub const ALL: [Method; [$($name),+].len()] = [$(Method::$variant),+];
        }
    };
}

methods! {
    /// Fixed 2 x 4 game of a learned Q-function (min-max Q-learning, Algorithm 2).
    M1 => { name: "m1", label: "M-1", needs_weights: true, colour: [33, 102, 172], marker: Circle, policy: |weights| {
        let model = weights.ok_or_else(|| ParamError::new("weights", "method m1 needs a trained weight vector"))?;
        Ok(Box::new(m1::M1Policy::with_model(model.clone().checked()?)))
    } },
    /// N x (N+1) game of time to capture and target heading (Algorithm 1).
    M2 => { name: "m2", label: "M-2", needs_weights: false, colour: [178, 24, 43], marker: Square,
        policy: |_| Ok(Box::new(m2::M2Policy::default())) },
    /// Fixed 2 x 4 game of heading reward plus the least next-state learning variable.
    M3 => { name: "m3", label: "M-3", needs_weights: false, colour: [27, 120, 55], marker: Triangle,
        policy: |_| Ok(Box::new(m3::M3Policy::default())) },
    /// Baseline: straight to the target, no game.
    Seek => { name: "seek", label: "Seek", needs_weights: false, colour: [64, 64, 64], marker: Diamond,
        policy: |_| Ok(Box::new(seek::SeekPolicy)) },
    /// An evader trained elsewhere ([`ExternalEvader`]), given with the evaluation.
    Policy => { name: "policy", label: "Policy", needs_weights: false, colour: [0, 150, 200], marker: Star,
        policy: |_| Err(ParamError::new("methods", "method policy plays an ONNX evader: give one to play")) },
}

impl Method {
    /// Its row of [`METHODS`] (declared in the same order, so the discriminant indexes it).
    pub fn info(self) -> &'static MethodInfo {
        &METHODS[self as usize]
    }

    pub fn as_str(self) -> &'static str {
        self.info().name
    }

    /// The paper's label, "M-2" etc.
    pub fn label(self) -> &'static str {
        self.info().label
    }

    /// Whether the method needs learned weights.
    pub fn needs_weights(self) -> bool {
        self.info().needs_weights
    }

    /// Whether it is one of pegq's own (it needs no evader from outside).
    pub fn is_built_in(self) -> bool {
        self != Method::Policy
    }

    /// A fresh policy for this method (policies hold only scratch buffers, no game state).
    /// M-1 needs `weights`; the other methods ignore them. [`Method::Policy`]'s comes from its
    /// [`ExternalEvader`] instead.
    pub fn policy(self, weights: Option<&QModel>) -> Result<Box<dyn EvaderPolicy>, ParamError> {
        (self.info().new_policy)(weights)
    }

    fn unknown(s: &str) -> String {
        let names: Vec<&str> = METHODS.iter().map(|m| m.name).collect();
        format!("unknown method '{s}' (expected one of: {})", names.join(", "))
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for Method {
    type Err = String;
    /// Either spelling: the name (`m2`) or the label (`M-2`), in any case.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let lower = s.trim().to_ascii_lowercase().replace('-', "");
        Method::ALL.into_iter().find(|m| m.as_str() == lower).ok_or_else(|| Method::unknown(s))
    }
}

impl Serialize for Method {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(self.as_str())
    }
}

impl<'de> Deserialize<'de> for Method {
    /// The name alone, as the API and the store write it.
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let name = std::borrow::Cow::<'de, str>::deserialize(deserializer)?;
        Method::ALL
            .into_iter()
            .find(|m| m.as_str() == name)
            .ok_or_else(|| serde::de::Error::custom(Method::unknown(&name)))
    }
}

/// What an evader policy decided at one stage.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decision {
    /// Unit input of the evader.
    pub direction: Vec2,
    /// The pure strategy (column of the stage game) that was sampled.
    pub action: usize,
}

/// An evader policy. Implementations keep scratch buffers between calls, so one instance is
/// used by one thread at a time, but hold no state of the episode: the decision is a function
/// of the game, the positions and the random stream.
pub trait EvaderPolicy: Send {
    fn method(&self) -> Method;

    /// Decide the evader's input at `state` (which is not terminal).
    fn decide(&mut self, game: &Game, state: &GameState, rng: &mut EngineRng) -> Decision;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::q::QWeights;

    #[test]
    fn every_method_has_its_row_and_its_names_agree() {
        assert_eq!(METHODS.len(), Method::ALL.len());
        for (i, method) in Method::ALL.into_iter().enumerate() {
            let row = method.info();
            assert_eq!(row.method, method);
            assert_eq!(METHODS[i].method, method);
            assert_eq!(serde_json::to_value(method).unwrap(), row.name);
            assert_eq!(serde_json::from_value::<Method>(row.name.into()).unwrap(), method);
            assert_eq!(row.label.parse::<Method>().unwrap(), method);
            let weights = Some(QWeights([1.0, 0.0, 0.0, 0.0]).into());
            if method.is_built_in() {
                assert_eq!(method.policy(weights.as_ref()).unwrap().method(), method);
                assert_eq!(method.policy(None).is_err(), row.needs_weights);
            } else {
                // Its policy comes with the evaluation (an ONNX evader), never from weights.
                let refused = method.policy(weights.as_ref()).err().expect("method policy needs an evader");
                assert!(refused.message.contains("ONNX"), "{}", refused.message);
            }
        }
        let colours: std::collections::BTreeSet<[u8; 3]> = METHODS.iter().map(|m| m.colour).collect();
        assert_eq!(colours.len(), METHODS.len(), "every method has a colour of its own");
        assert!(serde_json::from_value::<Method>("M-2".into()).is_err(), "the API takes names alone");
    }

    #[test]
    fn methods_parse_in_either_spelling() {
        assert_eq!("m2".parse::<Method>().unwrap(), Method::M2);
        assert_eq!("M-3".parse::<Method>().unwrap(), Method::M3);
        let err = "m9".parse::<Method>().unwrap_err();
        assert!(err.contains("m9") && err.contains("m2"), "{err}");
    }
}

#[cfg(test)]
mod reference_tests {
    use super::*;
    use crate::evaluation::{EvaluationSpec, Evaluator};
    use crate::params::GameSpec;
    use crate::pursuit::PursuitPolicy;
    use crate::q::QWeights;
    use crate::reference;
    use crate::rng::{sample_index, stream, Stream};
    use crate::solver::exact::solve_2xn;

    /// The optimised M-1 and M-3 decisions pick the same actions as the reference features
    /// fed through the same payoff, solver and random stream, on states of real games.
    #[test]
    fn m1_and_m3_decide_like_the_reference() {
        let linear = QWeights([1.05, 4.1, 3.25, 1.47]);
        let weights: QModel = linear.into();
        for pursuers in [1, 3, 5, 12] {
            let spec = EvaluationSpec {
                game: GameSpec { pursuers, ..GameSpec::paper_table1() },
                methods: vec![Method::M3],
                episodes: 6,
                seed: 21,
                pursuit: PursuitPolicy::Relay,
                weights: None,
                initial_conditions: None,
            };
            let evaluator = Evaluator::new(&spec).unwrap();
            let game = evaluator.game();
            let mut checked = 0;
            for index in 0..6 {
                let t = evaluator.play(Method::M3, index, true).trajectory.unwrap();
                for k in (0..t.actions.len()).step_by(3) {
                    let state = t.state_at(k);
                    let f = reference::stage_features(game, state.evader, &state.pursuers, state.target);
                    for method in [Method::M1, Method::M3] {
                        let m = match method {
                            Method::M1 => crate::q::q_matrix(&linear, &f),
                            _ => m3::m3_matrix(&f),
                        };
                        let expected =
                            sample_index(&solve_2xn(&m).col_strategy, &mut stream(5, k as u64, Stream::Actions));
                        let mut policy = method.policy(Some(&weights)).unwrap();
                        let got = policy.decide(game, &state, &mut stream(5, k as u64, Stream::Actions));
                        assert_eq!(got.action, expected, "{method} at stage {k} of episode {index}, N = {pursuers}");
                        assert!((got.direction - f.directions[expected]).norm() < 1e-9);
                        checked += 1;
                    }
                }
            }
            assert!(checked > 100);
        }
    }
}
