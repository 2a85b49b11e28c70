//! The Q-functions M-1 plays and learns: the paper's linear Q = w . zeta, or a small network
//! over the same features (the paper's proposed next step). Either fills the 2 x 4 matrix of
//! a stage, whose LP solution gives the mixed strategies exactly as in M-1; a model trained
//! with the pursuers' play in the environment instead plays the best of the four evader
//! actions against the relay row.

mod linear;
pub mod mlp;

use serde::{Deserialize, Serialize};

use super::learning_state::StageFeatures;
pub use linear::{q_matrix, QWeights};
pub use mlp::{Activation, Mlp, MlpScratch};

/// A Q-function of the 4 features of an action pair.
#[derive(Clone, Debug, PartialEq)]
pub enum QFunction {
    Linear(QWeights),
    Mlp(Mlp),
}

impl QFunction {
    /// Q(x).
    #[inline]
    pub fn value(&self, x: &[f64; 4], scratch: &mut MlpScratch) -> f64 {
        match self {
            QFunction::Linear(w) => w.q(x),
            QFunction::Mlp(net) => net.value(x, scratch),
        }
    }

    /// Q(x), with dQ/dtheta in `gradient` (one entry per parameter).
    pub fn value_and_gradient(&self, x: &[f64; 4], scratch: &mut MlpScratch, gradient: &mut [f64]) -> f64 {
        match self {
            QFunction::Linear(w) => {
                gradient.copy_from_slice(x);
                w.q(x)
            }
            QFunction::Mlp(net) => net.value_and_gradient(x, scratch, gradient),
        }
    }

    /// Every parameter, in the order of the gradient.
    pub fn params(&self) -> &[f64] {
        match self {
            QFunction::Linear(w) => &w.0,
            QFunction::Mlp(net) => net.params(),
        }
    }

    pub fn params_mut(&mut self) -> &mut [f64] {
        match self {
            QFunction::Linear(w) => &mut w.0,
            QFunction::Mlp(net) => net.params_mut(),
        }
    }
}

/// Running mean and variance of the features a learner saw (Welford's update, in the order
/// they came), frozen with the weights: inputs are standardized by them.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Scaler {
    pub count: u64,
    pub mean: [f64; 4],
    /// Sum of squared deviations from the mean.
    pub m2: [f64; 4],
}

/// A feature with (almost) no spread is centred but not divided: 0/0 must not become NaN.
const MIN_SPREAD: f64 = 1e-9;

impl Scaler {
    pub fn observe(&mut self, x: &[f64; 4]) {
        self.count += 1;
        let n = self.count as f64;
        for ((mean, m2), x) in self.mean.iter_mut().zip(&mut self.m2).zip(x) {
            let delta = x - *mean;
            *mean += delta / n;
            *m2 += delta * (x - *mean);
        }
    }

    /// Standard deviation of each feature (1 before two observations).
    pub fn spread(&self) -> [f64; 4] {
        std::array::from_fn(|k| {
            if self.count < 2 {
                return 1.0;
            }
            let sd = (self.m2[k] / self.count as f64).sqrt();
            if sd < MIN_SPREAD {
                1.0
            } else {
                sd
            }
        })
    }

    #[inline]
    pub fn scale(&self, x: &[f64; 4]) -> [f64; 4] {
        let spread = self.spread();
        std::array::from_fn(|k| (x[k] - self.mean[k]) / spread[k])
    }
}

/// What M-1 plays: a Q-function, the scaler of its inputs (if trained with one), and whether
/// it was trained with the pursuers' play in the environment (then it plays the best evader
/// action against the relay row instead of solving the 2 x 4 game).
#[derive(Clone, Debug, PartialEq)]
pub struct QModel {
    pub q: QFunction,
    pub scaler: Option<Scaler>,
    pub pursuers_in_env: bool,
}

impl From<QWeights> for QModel {
    /// The paper's M-1.
    fn from(w: QWeights) -> Self {
        QModel { q: QFunction::Linear(w), scaler: None, pursuers_in_env: false }
    }
}

/// The family of a Q-function, as a summary names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QKind {
    Linear,
    Mlp,
}

/// A model's family, shape and size without its parameters (a network's run to megabytes).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSummary {
    pub kind: QKind,
    /// A network's hidden layer widths.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hidden: Option<Vec<usize>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub activation: Option<Activation>,
    /// Every weight and bias.
    pub parameters: usize,
    pub standardized_inputs: bool,
    pub pursuers_in_env: bool,
}

/// How a model is stored and served: `{"kind": "linear", "w": [..]}` or `{"kind": "mlp",
/// "layers": [{"weights": [[..]], "bias": [..]}, ..], "activation"}`, with its scaler and
/// whether it plays against the pursuers in the environment.
#[derive(Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
enum StoredQ {
    Linear {
        w: [f64; 4],
        #[serde(default, skip_serializing_if = "Option::is_none")]
        scaler: Option<Scaler>,
        #[serde(default)]
        pursuers_in_env: bool,
    },
    Mlp {
        layers: Vec<mlp::Layer>,
        activation: Activation,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        scaler: Option<Scaler>,
        #[serde(default)]
        pursuers_in_env: bool,
    },
}

impl QModel {
    /// The paper's linear weights, when that is all the model is.
    pub fn papers_weights(&self) -> Option<QWeights> {
        match self {
            QModel { q: QFunction::Linear(w), scaler: None, pursuers_in_env: false } => Some(*w),
            _ => None,
        }
    }

    /// What a listing shows of the model: its family, shape and size, never its parameters.
    pub fn summary(&self) -> ModelSummary {
        let (kind, hidden, activation) = match &self.q {
            QFunction::Linear(_) => (QKind::Linear, None, None),
            QFunction::Mlp(net) => (QKind::Mlp, Some(net.hidden().to_vec()), Some(net.activation())),
        };
        ModelSummary {
            kind,
            hidden,
            activation,
            parameters: self.q.params().len(),
            standardized_inputs: self.scaler.is_some(),
            pursuers_in_env: self.pursuers_in_env,
        }
    }

    /// The model in one line: its family and shape, and what it was trained with beyond the
    /// paper (input scaling, the pursuers in the environment).
    pub fn describe(&self) -> String {
        let mut text = match &self.q {
            QFunction::Mlp(net) => {
                format!("mlp {:?} {:?}, {} parameters", net.hidden(), net.activation(), net.params().len())
                    .to_lowercase()
            }
            QFunction::Linear(w) => format!("linear [{:.6}, {:.6}, {:.6}, {:.6}]", w.0[0], w.0[1], w.0[2], w.0[3]),
        };
        if self.scaler.is_some() {
            text.push_str(", standardized inputs");
        }
        if self.pursuers_in_env {
            text.push_str(", pursuers in the environment");
        }
        text
    }

    /// Every parameter finite (a diverged run is not a policy).
    pub fn checked(self) -> Result<Self, crate::params::ParamError> {
        if let QFunction::Linear(w) = &self.q {
            QWeights::checked(w.0)?;
        }
        Ok(self)
    }
}

impl Serialize for QModel {
    /// The paper's weights as their four numbers (as every spec stored them before networks);
    /// any other model as its tagged form.
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        if let Some(w) = self.papers_weights() {
            return w.serialize(serializer);
        }
        let (scaler, pursuers_in_env) = (self.scaler.clone(), self.pursuers_in_env);
        match &self.q {
            QFunction::Linear(w) => StoredQ::Linear { w: w.0, scaler, pursuers_in_env },
            QFunction::Mlp(net) => {
                StoredQ::Mlp { layers: net.layers(), activation: net.activation(), scaler, pursuers_in_env }
            }
        }
        .serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for QModel {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Either {
            Papers([f64; 4]),
            Stored(StoredQ),
        }
        let stored = match Either::deserialize(deserializer)? {
            Either::Papers(w) => return QWeights::checked(w).map(QModel::from).map_err(serde::de::Error::custom),
            Either::Stored(stored) => stored,
        };
        Ok(match stored {
            StoredQ::Linear { w, scaler, pursuers_in_env } => {
                let w = QWeights::checked(w).map_err(serde::de::Error::custom)?;
                QModel { q: QFunction::Linear(w), scaler, pursuers_in_env }
            }
            StoredQ::Mlp { layers, activation, scaler, pursuers_in_env } => {
                let net = Mlp::from_layers(&layers, activation).map_err(serde::de::Error::custom)?;
                QModel { q: QFunction::Mlp(net), scaler, pursuers_in_env }
            }
        })
    }
}

/// What M-1 can be given to play, in every shape pegq writes it: a training result
/// (`{"w": [...], ...}` for the paper's learner, `{"q": {...}, ...}` for any other, as `pegq
/// train --out` and the server's weights routes write them), a bare model (`{"kind": "mlp",
/// ...}`), or a bare array of four weights. Other fields of a result are ignored.
#[derive(Deserialize)]
#[serde(untagged)]
pub enum WeightsDocument {
    Learned { q: QModel },
    Result { w: [f64; 4] },
    Model(QModel),
}

impl WeightsDocument {
    /// The checked model (every parameter finite).
    pub fn into_model(self) -> Result<QModel, crate::params::ParamError> {
        match self {
            WeightsDocument::Learned { q } | WeightsDocument::Model(q) => q.checked(),
            WeightsDocument::Result { w } => QWeights::checked(w).map(QModel::from),
        }
    }

    /// What a document that is none of the shapes is told.
    pub const EXPECTED: &'static str =
        "expected {\"w\": [four numbers], ...}, {\"q\": {\"kind\": ...}, ...} or [four numbers]";
}

/// Rows of the stage matrix a model fills: both pursuer actions, or the relay row alone.
impl QModel {
    pub fn rows(&self) -> usize {
        if self.pursuers_in_env {
            1
        } else {
            2
        }
    }

    /// The network's input for features `zeta`.
    #[inline]
    pub fn input(&self, zeta: &[f64; 4]) -> [f64; 4] {
        match &self.scaler {
            Some(s) => s.scale(zeta),
            None => *zeta,
        }
    }

    /// The stage matrix M(i, j) = Q(psi, p_i, e_j) (row 1 left zero with the pursuers in the
    /// environment).
    pub fn matrix(&self, features: &StageFeatures, scratch: &mut MlpScratch) -> [[f64; 4]; 2] {
        let mut m = [[0.0; 4]; 2];
        let pairs = 4 * self.rows();
        let xs: [[f64; 4]; 8] = std::array::from_fn(|k| self.input(&features.zeta(k / 4, k % 4)));
        match &self.q {
            QFunction::Linear(w) => {
                for k in 0..pairs {
                    m[k / 4][k % 4] = w.q(&xs[k]);
                }
            }
            QFunction::Mlp(net) => {
                let mut values = [0.0; 8];
                net.values(&xs[..pairs], &mut values, scratch);
                for (k, v) in values.iter().enumerate().take(pairs) {
                    m[k / 4][k % 4] = *v;
                }
            }
        }
        m
    }
}

/// The best evader action of a row: the greatest entry, the first of equal ones.
#[inline]
pub fn best_action(row: &[f64; 4]) -> usize {
    let mut best = 0;
    for (j, v) in row.iter().enumerate().skip(1) {
        if *v > row[best] {
            best = j;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scaler_standardizes_what_it_saw() {
        let mut s = Scaler::default();
        for x in [[1.0, 0.0, 5.0, 2.0], [3.0, 0.0, 5.0, 4.0]] {
            s.observe(&x);
        }
        assert_eq!(s.mean, [2.0, 0.0, 5.0, 3.0]);
        // Spread 1 on the first and last feature; none on the constant ones, which are centred.
        assert_eq!(s.scale(&[3.0, 1.0, 5.0, 2.0]), [1.0, 1.0, 0.0, -1.0]);
        assert_eq!(Scaler::default().scale(&[0.5; 4]), [0.5; 4]);
    }

    #[test]
    fn the_best_action_is_the_first_greatest() {
        assert_eq!(best_action(&[0.1, 0.3, 0.3, -1.0]), 1);
        assert_eq!(best_action(&[2.0, 2.0, 2.0, 2.0]), 0);
    }
}
