//! Game parameters: the unchecked [`GameSpec`] people write, and the checked [`Game`] the
//! engine runs. A `Game` can only be made by [`GameSpec::build`], so every engine function can
//! rely on positive, finite speeds, radii and step.

use serde::{Deserialize, Serialize};

use super::geometry::Vec2;

/// Most pursuers a game may have (a guard against accidental huge allocations).
pub const MAX_PURSUERS: usize = 1_000;
/// Most stages one episode may take (`max_time / dt`), so that a typo in `dt` cannot hang a job.
pub const MAX_STAGES: u64 = 10_000_000;
/// The default time bound is this many times the evader's time to cross the arena diagonal.
pub const DEFAULT_TIME_BOUND_DIAGONALS: f64 = 2.0;

/// A parameter that is out of its domain, named as the user wrote it.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct ParamError {
    /// The parameter's name, or its path inside a nested object (`train.gamma`).
    pub field: std::borrow::Cow<'static, str>,
    pub message: String,
}

impl ParamError {
    pub fn new(field: impl Into<std::borrow::Cow<'static, str>>, message: impl Into<String>) -> Self {
        Self { field: field.into(), message: message.into() }
    }

    /// The same error for a parameter nested under `prefix` (`gamma` under `train`).
    pub fn within(self, prefix: &str) -> Self {
        Self { field: format!("{prefix}.{}", self.field).into(), message: self.message }
    }
}

/// The closed range a numeric parameter must lie in. Every range is finite and wide enough
/// for any experiment, and narrow enough that no product the engine forms overflows, loses
/// all precision or becomes NaN.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    pub min: f64,
    pub max: f64,
}

/// Speeds of every player.
pub const SPEED_BOUNDS: Bounds = Bounds { min: 1e-6, max: 1e6 };
/// The arena side and the capture and target radii.
pub const LENGTH_BOUNDS: Bounds = Bounds { min: 1e-6, max: 1e6 };
/// The step `dt` and the time bound `max_time`, in game time units.
pub const TIME_BOUNDS: Bounds = Bounds { min: 1e-6, max: 1e9 };
/// Positions given as initial conditions, in either coordinate.
pub const COORDINATE_LIMIT: f64 = 1e9;
/// M-1's weights, in absolute value.
pub const WEIGHT_LIMIT: f64 = 1e6;

/// Check that `value` lies in `bounds` (which excludes NaN and infinities).
pub fn within(field: &'static str, value: f64, bounds: Bounds) -> Result<f64, ParamError> {
    if (bounds.min..=bounds.max).contains(&value) {
        Ok(value)
    } else {
        Err(ParamError::new(
            field,
            format!("must be a number in [{:e}, {:e}], got {}", bounds.min, bounds.max, shown(value)),
        ))
    }
}

/// Check that `value` lies in the closed unit interval.
/// A number as an error message quotes it: as written when short, else in exponent form (so
/// `1e308` is not quoted back as 309 digits).
pub fn shown(v: f64) -> String {
    let plain = v.to_string();
    if plain.len() <= 12 {
        plain
    } else {
        format!("{v:e}")
    }
}

pub fn unit_interval(field: &'static str, value: f64) -> Result<f64, ParamError> {
    if (0.0..=1.0).contains(&value) {
        Ok(value)
    } else {
        Err(ParamError::new(field, format!("must be in [0, 1], got {}", shown(value))))
    }
}

/// When capture and arrival are detected.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum CaptureCheck {
    /// Anywhere along each step: both players move in straight lines during a step, so the
    /// least distance over the step has a closed form. Right at any step size.
    #[default]
    Continuous,
    /// At the sample points k dt only (the paper's letter): a pursuer whose step is longer than
    /// the capture radius can step past the evader.
    Sampled,
}

crate::named_enum!(CaptureCheck, "capture check", { Continuous => "continuous", Sampled => "sampled" });

impl CaptureCheck {
    /// What a stored spec without the field meant: specs before continuous checking existed
    /// were played sampled, so that is how they replay.
    fn stored_before_it_existed() -> Self {
        CaptureCheck::Sampled
    }
}

/// Where the players may go.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum Arena {
    /// The unbounded plane, as in the paper: [0, grid]^2 is only where games begin.
    #[default]
    Open,
    /// The square [0, grid]^2 with walls: a step that would leave it ends at the nearest
    /// point of the square to where the open plane would put the player (each coordinate
    /// clamped), reached along a straight line, so a player pushing into a wall slides along
    /// it. The policies are the open game's; only the players' positions are bounded.
    Walled,
}

crate::named_enum!(Arena, "arena", { Open => "open", Walled => "walled" });

impl Arena {
    /// Open specs store no arena, so specs stored before it existed read back unchanged.
    pub fn is_open(&self) -> bool {
        *self == Arena::Open
    }
}

/// The physical game as a user specifies it. Field names are the CLI flags in snake_case.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GameSpec {
    /// Number of pursuers N.
    pub pursuers: usize,
    /// Speed of every pursuer (ignored where `pursuer_speeds` is given).
    pub pursuer_speed: f64,
    /// Per-pursuer speeds for heterogeneous teams; length must equal `pursuers`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pursuer_speeds: Option<Vec<f64>>,
    pub evader_speed: f64,
    /// Side of the square arena [0, grid]^2 where initial conditions are drawn.
    pub grid: f64,
    /// Sampling period.
    pub dt: f64,
    /// ell: capture when a pursuer is within this distance.
    pub capture_radius: f64,
    /// epsilon: the evader succeeds within this distance of the target.
    pub target_radius: f64,
    /// T_f: the time bound; `None` means [`DEFAULT_TIME_BOUND_DIAGONALS`] diagonal crossings.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_time: Option<f64>,
    /// When capture and arrival are detected.
    #[serde(default = "CaptureCheck::stored_before_it_existed")]
    pub capture_check: CaptureCheck,
    /// Whether walls keep the players inside [0, grid]^2.
    #[serde(default, skip_serializing_if = "Arena::is_open")]
    pub arena: Arena,
}

impl GameSpec {
    /// The paper's training setting: N = 3, all speeds 1, unit arena, dt = ell = eps = 0.01.
    pub fn paper_training() -> Self {
        Self {
            pursuers: 3,
            pursuer_speed: 1.0,
            pursuer_speeds: None,
            evader_speed: 1.0,
            grid: 1.0,
            dt: 0.01,
            capture_radius: 0.01,
            target_radius: 0.01,
            max_time: None,
            capture_check: CaptureCheck::Continuous,
            arena: Arena::Open,
        }
    }

    /// The paper's Table I evaluation setting: N = 5, evader speed 0.9, arena 10.
    pub fn paper_table1() -> Self {
        Self { pursuers: 5, evader_speed: 0.9, grid: 10.0, ..Self::paper_training() }
    }

    /// The paper's Table II evaluation setting: N = 4, evader speed 1, arena 10.
    pub fn paper_table2() -> Self {
        Self { pursuers: 4, evader_speed: 1.0, grid: 10.0, ..Self::paper_training() }
    }

    /// Check every field and resolve the defaults.
    pub fn build(&self) -> Result<Game, ParamError> {
        if self.pursuers == 0 || self.pursuers > MAX_PURSUERS {
            return Err(ParamError::new(
                "pursuers",
                format!("must be between 1 and {MAX_PURSUERS}, got {}", self.pursuers),
            ));
        }
        let pursuer_speeds = match &self.pursuer_speeds {
            Some(speeds) => {
                if speeds.len() != self.pursuers {
                    return Err(ParamError::new(
                        "pursuer_speeds",
                        format!("has {} entries but there are {} pursuers", speeds.len(), self.pursuers),
                    ));
                }
                for &s in speeds {
                    within("pursuer_speeds", s, SPEED_BOUNDS)?;
                }
                speeds.clone()
            }
            None => vec![within("pursuer_speed", self.pursuer_speed, SPEED_BOUNDS)?; self.pursuers],
        };
        let evader_speed = within("evader_speed", self.evader_speed, SPEED_BOUNDS)?;
        let grid = within("grid", self.grid, LENGTH_BOUNDS)?;
        let dt = within("dt", self.dt, TIME_BOUNDS)?;
        let capture_radius = within("capture_radius", self.capture_radius, LENGTH_BOUNDS)?;
        let target_radius = within("target_radius", self.target_radius, LENGTH_BOUNDS)?;
        let max_time = match self.max_time {
            Some(t) => within("max_time", t, TIME_BOUNDS)?,
            None => within("max_time", default_max_time(grid, evader_speed), TIME_BOUNDS).map_err(|e| {
                ParamError::new("max_time", format!("the default (twice the diagonal crossing time) {}", e.message))
            })?,
        };
        if dt > max_time {
            return Err(ParamError::new(
                "dt",
                format!(
                    "must not exceed max_time ({}): the game would overrun its time bound, got {}",
                    shown(max_time),
                    shown(dt)
                ),
            ));
        }
        let stages = (max_time / dt).ceil();
        if stages > MAX_STAGES as f64 {
            return Err(ParamError::new(
                "max_time",
                format!(
                    "max_time / dt = {stages} stages exceeds the limit of {MAX_STAGES}; raise dt or lower max_time"
                ),
            ));
        }
        Ok(Game {
            spec: GameSpec { max_time: Some(max_time), pursuer_speeds: self.pursuer_speeds.clone(), ..self.clone() },
            pursuer_speeds,
            evader_speed,
            grid,
            dt,
            capture_radius,
            target_radius,
            max_time,
            max_stages: stages.max(1.0) as u32,
            capture_check: self.capture_check,
            arena: self.arena,
        })
    }
}

/// The default T_f: [`DEFAULT_TIME_BOUND_DIAGONALS`] times the evader's diagonal crossing time.
pub fn default_max_time(grid: f64, evader_speed: f64) -> f64 {
    DEFAULT_TIME_BOUND_DIAGONALS * std::f64::consts::SQRT_2 * grid / evader_speed
}

/// A checked game: every quantity positive and finite, `max_time` resolved.
#[derive(Clone, Debug, PartialEq)]
pub struct Game {
    spec: GameSpec,
    pursuer_speeds: Vec<f64>,
    evader_speed: f64,
    grid: f64,
    dt: f64,
    capture_radius: f64,
    target_radius: f64,
    max_time: f64,
    max_stages: u32,
    capture_check: CaptureCheck,
    arena: Arena,
}

impl Game {
    /// The spec with defaults filled in (`max_time` resolved).
    pub fn spec(&self) -> &GameSpec {
        &self.spec
    }
    pub fn pursuers(&self) -> usize {
        self.pursuer_speeds.len()
    }
    pub fn pursuer_speeds(&self) -> &[f64] {
        &self.pursuer_speeds
    }
    pub fn evader_speed(&self) -> f64 {
        self.evader_speed
    }
    pub fn grid(&self) -> f64 {
        self.grid
    }
    pub fn dt(&self) -> f64 {
        self.dt
    }
    pub fn capture_radius(&self) -> f64 {
        self.capture_radius
    }
    pub fn target_radius(&self) -> f64 {
        self.target_radius
    }
    /// T_f, the time bound; also the value of "no capture possible" in the payoffs.
    pub fn max_time(&self) -> f64 {
        self.max_time
    }
    /// K_bar = ceil(T_f / dt): the episode times out after this many stages.
    pub fn max_stages(&self) -> u32 {
        self.max_stages
    }
    pub fn capture_check(&self) -> CaptureCheck {
        self.capture_check
    }
    pub fn arena(&self) -> Arena {
        self.arena
    }
    /// The move a player at `from` makes when the open plane would move it by `step`: that
    /// step itself in the open arena (bit for bit); in the walled one, the move to the point
    /// of [0, grid]^2 nearest to `from + step` (see [`Arena`]).
    pub fn arena_move(&self, from: Vec2, step: Vec2) -> Vec2 {
        match self.arena {
            Arena::Open => step,
            Arena::Walled => {
                let to = from + step;
                Vec2::new(to.x.clamp(0.0, self.grid), to.y.clamp(0.0, self.grid)) - from
            }
        }
    }
    /// The same game with a different number of pursuers (all at `pursuer_speed`).
    pub fn with_pursuers(&self, pursuers: usize) -> Result<Game, ParamError> {
        GameSpec { pursuers, pursuer_speeds: None, ..self.spec.clone() }.build()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_defaults_build() {
        let game = GameSpec::paper_table1().build().unwrap();
        assert_eq!(game.pursuers(), 5);
        assert_eq!(game.pursuer_speeds(), &[1.0; 5]);
        let expected_tf = 2.0 * 2f64.sqrt() * 10.0 / 0.9;
        assert!((game.max_time() - expected_tf).abs() < 1e-12);
        assert_eq!(game.max_stages(), (expected_tf / 0.01).ceil() as u32);
        assert_eq!(game.spec().max_time, Some(game.max_time()));
    }

    #[test]
    fn bad_values_name_their_field() {
        let cases: Vec<(GameSpec, &str)> = vec![
            (GameSpec { pursuers: 0, ..GameSpec::paper_training() }, "pursuers"),
            (GameSpec { evader_speed: 0.0, ..GameSpec::paper_training() }, "evader_speed"),
            (GameSpec { pursuer_speed: -1.0, ..GameSpec::paper_training() }, "pursuer_speed"),
            (GameSpec { dt: f64::NAN, ..GameSpec::paper_training() }, "dt"),
            (GameSpec { grid: f64::INFINITY, ..GameSpec::paper_training() }, "grid"),
            (GameSpec { capture_radius: 0.0, ..GameSpec::paper_training() }, "capture_radius"),
            (GameSpec { target_radius: -0.1, ..GameSpec::paper_training() }, "target_radius"),
            (GameSpec { max_time: Some(0.0), ..GameSpec::paper_training() }, "max_time"),
            (GameSpec { max_time: Some(1e9), ..GameSpec::paper_training() }, "max_time"),
            (GameSpec { dt: 100.0, max_time: Some(1.0), ..GameSpec::paper_training() }, "dt"),
            (GameSpec { evader_speed: 1e308, ..GameSpec::paper_training() }, "evader_speed"),
            (GameSpec { evader_speed: 1e-300, ..GameSpec::paper_training() }, "evader_speed"),
            (GameSpec { grid: 1e300, ..GameSpec::paper_training() }, "grid"),
            (GameSpec { capture_radius: 1e7, ..GameSpec::paper_training() }, "capture_radius"),
            (GameSpec { pursuer_speeds: Some(vec![1.0, 1e200, 1.0]), ..GameSpec::paper_training() }, "pursuer_speeds"),
            (GameSpec { pursuer_speeds: Some(vec![1.0]), ..GameSpec::paper_training() }, "pursuer_speeds"),
            (GameSpec { pursuer_speeds: Some(vec![1.0, 1.0, 0.0]), ..GameSpec::paper_training() }, "pursuer_speeds"),
        ];
        for (spec, field) in cases {
            let err = spec.build().unwrap_err();
            assert_eq!(err.field, field, "{err}");
        }
    }

    #[test]
    fn heterogeneous_speeds_are_kept() {
        let spec = GameSpec { pursuer_speeds: Some(vec![1.0, 1.2, 0.8]), ..GameSpec::paper_training() };
        assert_eq!(spec.build().unwrap().pursuer_speeds(), &[1.0, 1.2, 0.8]);
    }

    #[test]
    fn spec_round_trips_through_json_and_rejects_unknown_fields() {
        let spec = GameSpec::paper_table2();
        let json = serde_json::to_string(&spec).unwrap();
        assert_eq!(serde_json::from_str::<GameSpec>(&json).unwrap(), spec);
        let bad = json.replace("\"grid\"", "\"gird\"");
        assert!(serde_json::from_str::<GameSpec>(&bad).is_err());
        // A spec stored before capture checks existed replays as it was played: sampled.
        let mut old: serde_json::Value = serde_json::from_str(&json).unwrap();
        old.as_object_mut().unwrap().remove("capture_check");
        assert_eq!(serde_json::from_value::<GameSpec>(old).unwrap().capture_check, CaptureCheck::Sampled);
    }
}
