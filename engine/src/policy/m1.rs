//! M-1: the fixed 2 x 4 game whose entries are a learned Q-function,
//! Q(psi, p_i, e_j) = w . zeta(psi, p_i, e_j), zeta = [H(e_j), psi'_1, psi'_2, psi'_3].

use super::{Decision, EvaderPolicy, Method};
use crate::dynamics::GameState;
use crate::learning_state::{stage_features, FeatureScratch};
use crate::params::Game;
use crate::q::{best_action, q_matrix, MlpScratch, QFunction, QModel, QWeights};
use crate::rng::{sample_index, EngineRng};
use crate::solver::exact::solve_2xn;

#[derive(Debug)]
pub struct M1Policy {
    q: M1Q,
    scratch: FeatureScratch,
    mlp: MlpScratch,
}

/// The paper's linear weights (kept apart: their matrix is a handful of multiplications), or
/// any other learned model.
#[derive(Debug)]
enum M1Q {
    Paper(QWeights),
    Model(QModel),
}

impl M1Policy {
    pub fn new(weights: QWeights) -> Self {
        Self { q: M1Q::Paper(weights), scratch: FeatureScratch::default(), mlp: MlpScratch::default() }
    }

    /// M-1 playing a learned model: the 2 x 4 game of its Q-function, or (trained with the
    /// pursuers in the environment) the best evader action against the relay row.
    pub fn with_model(model: QModel) -> Self {
        let q = match model {
            QModel { q: QFunction::Linear(w), scaler: None, pursuers_in_env: false } => M1Q::Paper(w),
            model => M1Q::Model(model),
        };
        Self { q, scratch: FeatureScratch::default(), mlp: MlpScratch::default() }
    }
}

impl EvaderPolicy for M1Policy {
    fn method(&self) -> Method {
        Method::M1
    }

    fn decide(&mut self, game: &Game, state: &GameState, rng: &mut EngineRng) -> Decision {
        let features = stage_features(game, state.evader, &state.pursuers, state.target, &mut self.scratch);
        let action = match &self.q {
            M1Q::Paper(weights) => sample_index(&solve_2xn(&q_matrix(weights, &features)).col_strategy, rng),
            M1Q::Model(model) => {
                let m = model.matrix(&features, &mut self.mlp);
                if model.pursuers_in_env {
                    best_action(&m[0])
                } else {
                    sample_index(&solve_2xn(&m).col_strategy, rng)
                }
            }
        };
        Decision { direction: features.directions[action], action }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Vec2;
    use crate::params::GameSpec;
    use crate::policy::m3::m3_matrix;
    use crate::rng::{stream, Stream};

    #[test]
    fn the_q_matrix_is_the_weighted_features() {
        let game = GameSpec::paper_training().build().unwrap();
        let pursuers = [Vec2::new(0.1, 0.2), Vec2::new(0.7, 0.4), Vec2::new(0.45, 0.9)];
        let f =
            stage_features(&game, Vec2::new(0.5, 0.5), &pursuers, Vec2::new(0.9, 0.1), &mut FeatureScratch::default());
        let w = QWeights([0.5, -1.0, 2.0, 0.25]);
        let m = q_matrix(&w, &f);
        let z = f.zeta(1, 3);
        assert_eq!(m[1][3], 0.5 * z[0] - z[1] + 2.0 * z[2] + 0.25 * z[3]);
        // Heading-only weights make every row the heading reward.
        let heading_only = q_matrix(&QWeights([1.0, 0.0, 0.0, 0.0]), &f);
        assert_eq!(heading_only[0], f.heading);
        assert_eq!(heading_only[1], f.heading);
        // The matrix is bounded by the weights: H in [-1, 1], psi' in [0, 1].
        assert!(m3_matrix(&f).iter().flatten().all(|v| (-1.0..=2.0).contains(v)));
    }

    /// A stage of a training game with the target to the lower right of the evader.
    fn a_stage() -> GameState {
        GameState {
            evader: Vec2::new(0.5, 0.5),
            pursuers: vec![Vec2::new(0.1, 0.9), Vec2::new(0.2, 0.1), Vec2::new(0.95, 0.95)],
            target: Vec2::new(0.9, 0.2),
            stage: 0,
        }
    }

    #[test]
    fn heading_only_weights_seek_the_target() {
        let game = GameSpec::paper_training().build().unwrap();
        let state = a_stage();
        let mut policy = M1Policy::new(QWeights([1.0, 0.0, 0.0, 0.0]));
        let d = policy.decide(&game, &state, &mut stream(0, 0, Stream::Actions));
        assert_eq!(d.action, 2);
    }

    #[test]
    fn a_model_plays_its_q_functions_game() {
        use crate::q::{Activation, Mlp, QFunction, QModel};
        let game = GameSpec::paper_training().build().unwrap();
        let state = a_stage();
        // The paper's weights as a model play exactly as the weights do.
        let w = QWeights([1.05, 4.1, 3.25, 1.47]);
        let (mut a, mut b) = (M1Policy::new(w), M1Policy::with_model(w.into()));
        for k in 0..20 {
            let (da, db) = (
                a.decide(&game, &state, &mut stream(k, 0, Stream::Actions)),
                b.decide(&game, &state, &mut stream(k, 0, Stream::Actions)),
            );
            assert_eq!((da.action, da.direction), (db.action, db.direction));
        }
        // Heading-only weights against the relay row, in the environment: straight to the
        // target, without sampling.
        let env = QModel { q: QFunction::Linear(QWeights([1.0, 0.0, 0.0, 0.0])), scaler: None, pursuers_in_env: true };
        let mut policy = M1Policy::with_model(env);
        for k in 0..5 {
            assert_eq!(policy.decide(&game, &state, &mut stream(k, 0, Stream::Actions)).action, 2);
        }
        // A network plays one of the four actions.
        let net = Mlp::new(&[8], Activation::Relu, &mut stream(1, 1, Stream::Weights)).unwrap();
        let mut policy = M1Policy::with_model(QModel { q: QFunction::Mlp(net), scaler: None, pursuers_in_env: false });
        assert!(policy.decide(&game, &state, &mut stream(0, 0, Stream::Actions)).action < 4);
    }

    #[test]
    fn non_finite_weights_are_rejected() {
        assert!(QWeights::checked([1.0, f64::NAN, 0.0, 0.0]).is_err());
        assert!(QWeights::checked([1.0, 2.0, 3.0, 4.0]).is_ok());
    }
}
