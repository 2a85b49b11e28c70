//! The game's fields as every kind of job takes them ([`GameInput`], also the command line's
//! game flags), their names ([`GAME_FIELDS`]), and the flat form in which jobs store an engine
//! spec with its game's fields at the top level ([`flat_game`]).

use std::sync::LazyLock;

use serde::Deserialize;
use serde_json::{Map, Value};

use super::json::serde_fields;
use crate::engine::params::{Arena, CaptureCheck, GameSpec};

/// Game fields shared by every kind of job; `None` takes the kind's default. The same struct
/// is the command line's game flags (`--pursuers`, `--evader-speed`, ...), so the fields are
/// listed here alone; [`GAME_FIELDS`] is read off it.
#[derive(Clone, Debug, Default, Deserialize, clap::Args)]
#[serde(deny_unknown_fields)]
pub struct GameInput {
    /// Number of pursuers N [eval: 5, train: 3].
    #[arg(long)]
    pub pursuers: Option<usize>,
    /// Speed of every pursuer [1].
    #[arg(long, allow_negative_numbers = true)]
    pub pursuer_speed: Option<f64>,
    /// Per-pursuer speeds (comma separated), overriding --pursuer-speed.
    #[arg(long, allow_negative_numbers = true, value_delimiter = ',')]
    pub pursuer_speeds: Option<Vec<f64>>,
    /// Evader speed [eval: 0.9, train: 1].
    #[arg(long, allow_negative_numbers = true)]
    pub evader_speed: Option<f64>,
    /// Side of the square arena in which initial conditions are drawn [eval: 10, train: 1].
    #[arg(long, allow_negative_numbers = true)]
    pub grid: Option<f64>,
    /// Sampling period, in game time units (distance over speed) [0.01].
    #[arg(long, allow_negative_numbers = true)]
    pub dt: Option<f64>,
    /// Capture radius ell [0.01].
    #[arg(long, allow_negative_numbers = true)]
    pub capture_radius: Option<f64>,
    /// Target radius epsilon [0.01].
    #[arg(long, allow_negative_numbers = true)]
    pub target_radius: Option<f64>,
    /// Time bound T_f, in game time units [twice the evader's time to cross the arena
    /// diagonal].
    #[arg(long, allow_negative_numbers = true)]
    pub max_time: Option<f64>,
    /// When capture and arrival are detected: continuous (anywhere along each step) or
    /// sampled (at the stages k dt only, the paper's letter) [continuous].
    #[arg(long)]
    pub capture_check: Option<CaptureCheck>,
    /// open (the unbounded plane, the paper's) or walled (walls keep every player inside
    /// [0, grid]^2: a step that would cross one ends at it) [open].
    #[arg(long)]
    pub arena: Option<Arena>,
}

/// The names of [`GameInput`]'s fields, as the API takes them.
pub static GAME_FIELDS: LazyLock<&'static [&'static str]> = LazyLock::new(serde_fields::<GameInput>);

/// Split a params object into its game fields and the rest (serde cannot combine
/// `flatten` with `deny_unknown_fields`, so the two parts are deserialized one by one).
pub fn split_game_fields(params: Map<String, Value>) -> (Map<String, Value>, Map<String, Value>) {
    params.into_iter().partition(|(key, _)| GAME_FIELDS.contains(&key.as_str()))
}

impl GameInput {
    /// The spec with every unset field taken from `base`.
    pub fn over(&self, base: GameSpec) -> GameSpec {
        GameSpec {
            pursuers: self.pursuers.unwrap_or(base.pursuers),
            pursuer_speed: self.pursuer_speed.unwrap_or(base.pursuer_speed),
            pursuer_speeds: self.pursuer_speeds.clone().or(base.pursuer_speeds),
            evader_speed: self.evader_speed.unwrap_or(base.evader_speed),
            grid: self.grid.unwrap_or(base.grid),
            dt: self.dt.unwrap_or(base.dt),
            capture_radius: self.capture_radius.unwrap_or(base.capture_radius),
            target_radius: self.target_radius.unwrap_or(base.target_radius),
            max_time: self.max_time.or(base.max_time),
            capture_check: self.capture_check.unwrap_or(base.capture_check),
            arena: self.arena.unwrap_or(base.arena),
        }
    }
}

/// How jobs store an engine spec: the fields of its `game` at the top level beside its own,
/// one flat object named like the command-line flags. The stored form is read off the spec
/// itself, so it has no field list to keep in step.
pub mod flat_game {
    use serde::de::DeserializeOwned;
    use serde::{Deserialize, Serialize};
    use serde_json::{Map, Value};

    use super::split_game_fields;

    /// `spec` as one object with its game's fields lifted out of `game`.
    pub fn flatten(spec: &impl Serialize) -> Result<Map<String, Value>, serde_json::Error> {
        let Value::Object(mut object) = serde_json::to_value(spec)? else {
            return Err(serde::ser::Error::custom("a spec serializes as an object"));
        };
        if let Some(Value::Object(game)) = object.remove("game") {
            object.extend(game);
        }
        Ok(object)
    }

    /// The spec from a flat object: its game fields go back into `game`.
    pub fn nest<T: DeserializeOwned>(object: Map<String, Value>) -> Result<T, serde_json::Error> {
        let (game, mut rest) = split_game_fields(object);
        rest.insert("game".into(), Value::Object(game));
        serde_json::from_value(Value::Object(rest))
    }

    pub fn serialize<S: serde::Serializer>(spec: &impl Serialize, serializer: S) -> Result<S::Ok, S::Error> {
        flatten(spec).map_err(serde::ser::Error::custom)?.serialize(serializer)
    }

    pub fn deserialize<'de, T: DeserializeOwned, D: serde::Deserializer<'de>>(deserializer: D) -> Result<T, D::Error> {
        nest(Map::deserialize(deserializer)?).map_err(serde::de::Error::custom)
    }
}
