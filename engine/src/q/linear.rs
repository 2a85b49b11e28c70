//! The paper's linear Q-function, Q(psi, p_i, e_j) = w . zeta(psi, p_i, e_j), and the M-1
//! stage matrix it fills.

use serde::{Deserialize, Serialize};

use crate::learning_state::StageFeatures;
use crate::params::{ParamError, WEIGHT_LIMIT};

/// Weights of the linear Q-function, in the order of zeta: heading, psi'_1, psi'_2, psi'_3.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct QWeights(pub [f64; 4]);

impl QWeights {
    /// Weights must be finite numbers (a diverged training run is not a policy).
    pub fn checked(w: [f64; 4]) -> Result<Self, ParamError> {
        if w.iter().all(|v| v.abs() <= WEIGHT_LIMIT) {
            Ok(Self(w))
        } else {
            Err(ParamError::new(
                "weights",
                format!("every weight must be a number in [-{WEIGHT_LIMIT:e}, {WEIGHT_LIMIT:e}], got {w:?}"),
            ))
        }
    }

    /// Q = w . zeta.
    #[inline]
    pub fn q(&self, zeta: &[f64; 4]) -> f64 {
        self.0[0] * zeta[0] + self.0[1] * zeta[1] + self.0[2] * zeta[2] + self.0[3] * zeta[3]
    }
}

/// The M-1 payoff matrix M_k(i, j) = Q(psi(k), p_i, e_j).
#[inline]
pub fn q_matrix(weights: &QWeights, features: &StageFeatures) -> [[f64; 4]; 2] {
    let mut m = [[0.0; 4]; 2];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, entry) in row.iter_mut().enumerate() {
            *entry = weights.q(&features.zeta(i, j));
        }
    }
    m
}
