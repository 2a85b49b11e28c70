//! A study cut into cells: each cell's setting and the evaluations that play its games.

use serde_json::{json, Map, Value};

use super::{M1Run, RunModel, StudyParams, TRAIN_PREFIX};
use crate::domain::params::{EvaluateInput, EvaluateParams, TrainParams};
use crate::domain::policy::{check_policy_list, PlayedPolicy, MAX_EVALUATION_POLICIES};
use crate::domain::WeightsId;
use crate::engine::params::ParamError;
use crate::engine::policy::Method;
use crate::engine::policy::MethodLabel;
use crate::engine::q::QModel;
use crate::engine::q::QWeights;

/// One cell: the values of the varied parameters and the evaluations that play its games.
#[derive(Clone, Debug)]
pub struct CellPlan {
    pub index: usize,
    /// Varied parameter to its value in this cell.
    pub setting: Map<String, Value>,
    /// The methods without weights (None when the study runs only m1).
    pub base: Option<EvaluateParams>,
    /// Indices into [`StudyParams::m1_runs`] of the weights this cell evaluates.
    pub m1_runs: Vec<usize>,
    /// The study's policies that play this cell's games (those of its number of pursuers).
    pub policies: Vec<PlayedPolicy>,
    /// M-1's evaluation, but for the weights.
    m1_template: Option<EvaluateInput>,
    /// The cell's games, for its policies' evaluations (None without policies).
    games: Option<EvaluateParams>,
}

impl CellPlan {
    /// The evaluation of M-1 with run `run`'s weights.
    pub fn m1_params(&self, weights_id: WeightsId, q: &QModel) -> Result<EvaluateParams, ParamError> {
        let template = self.m1_template.as_ref().expect("m1 cells have a template");
        EvaluateInput { weights_id: Some(weights_id), ..template.clone() }.resolve(Some(q.clone()), u64::MAX)
    }

    /// Evaluations of the cell: the base one (if any) first, then one per M-1 run, then one
    /// per policy.
    pub fn evaluation_count(&self) -> usize {
        usize::from(self.base.is_some()) + self.m1_runs.len() + self.policies.len()
    }

    /// The cell's evaluations in that order, each with its M-1 run (`None` for the base one
    /// and the policies'; a policy's names it in [`EvaluateParams::played_policy`]).
    /// `weights[r]` is run r's vector and its stored id (`None`: trained here, not stored).
    pub fn evaluations(&self, weights: &[RunModel]) -> Result<Vec<(Option<usize>, EvaluateParams)>, ParamError> {
        let mut planned = Vec::with_capacity(self.evaluation_count());
        if let Some(base) = &self.base {
            planned.push((None, base.clone()));
        }
        for &run in &self.m1_runs {
            let (id, q) = &weights[run];
            // An unstored vector is named by no id; the id only labels the evaluation.
            planned.push((Some(run), self.m1_params(id.unwrap_or(WeightsId(0)), q)?));
        }
        if let Some(games) = &self.games {
            planned.extend(self.policies.iter().map(|p| (None, games.for_policy(p.clone()))));
        }
        Ok(planned)
    }
}

impl StudyParams {
    /// The varied values of cell `index`: the cartesian product in parameter-name order, the
    /// last name varying fastest.
    pub fn setting(&self, index: usize) -> Map<String, Value> {
        let mut rest = index;
        let mut setting = Map::new();
        for (key, values) in self.vary.iter().rev() {
            setting.insert(key.clone(), values[rest % values.len()].clone());
            rest /= values.len();
        }
        setting
    }

    /// The varied training parameters of cell `index` (`train.*` to its value).
    pub fn train_setting(&self, index: usize) -> Map<String, Value> {
        self.setting(index).into_iter().filter(|(k, _)| k.starts_with(TRAIN_PREFIX)).collect()
    }

    pub(super) fn cell_input(&self, index: usize) -> Result<EvaluateInput, ParamError> {
        let mut object = self.game.clone();
        object.extend(self.setting(index).into_iter().filter(|(k, _)| !k.starts_with(TRAIN_PREFIX)));
        object.insert("episodes".into(), json!(self.episodes));
        object.insert("seed".into(), json!(self.seed));
        let input = EvaluateInput::from_json(object)?;
        Ok(EvaluateInput {
            methods: Some(self.methods.iter().copied().filter(|m| *m != Method::M1).collect()),
            ..input
        })
    }

    /// Cell `index`, resolved.
    pub fn cell(&self, index: usize) -> Result<CellPlan, ParamError> {
        let input = self.cell_input(index)?;
        let base_methods = input.methods();
        let base = if base_methods.is_empty() { None } else { Some(input.resolve(None, u64::MAX)?) };
        let games = match &base {
            Some(b) => b.clone(),
            None => EvaluateInput { methods: Some(vec![Method::Seek]), ..input.clone() }.resolve(None, u64::MAX)?,
        };
        let evader_speed = games.game.evader_speed;
        let policies: Vec<PlayedPolicy> =
            self.policies.iter().filter(|p| p.pursuers == games.game.pursuers).cloned().collect();
        let train_setting = self.train_setting(index);
        let m1_runs: Vec<usize> = self
            .m1_runs
            .iter()
            .enumerate()
            .filter(|(_, r)| r.serves(evader_speed, &train_setting))
            .map(|(i, _)| i)
            .collect();
        let m1_template =
            (!self.m1_runs.is_empty()).then(|| EvaluateInput { methods: Some(vec![Method::M1]), ..input });
        let games = (!policies.is_empty()).then_some(games);
        let plan = CellPlan { index, setting: self.setting(index), base, m1_runs, policies, m1_template, games };
        if let Some(template) = &plan.m1_template {
            // The weights only matter once trained; any valid vector checks the rest.
            template.resolve(Some(QWeights([1.0; 4]).into()), u64::MAX)?;
        }
        Ok(plan)
    }

    /// Games the study plays at most: every method's episodes in every cell (each M-1 run
    /// its own method, each policy at its game cost) and every training run's episodes up to
    /// its `max_episodes`.
    pub fn work(&self) -> u64 {
        let training = self
            .m1_runs
            .iter()
            .map(|r| match r {
                M1Run::Trained { params, .. } => params.max_work(),
                M1Run::Stored { .. } => 0,
            })
            .fold(0u64, u64::saturating_add);
        (0..self.cells).fold(training, |work, i| {
            let plays = self.cell(i).map_or(0, |c| {
                let methods = (c.base.as_ref().map_or(0, |b| b.methods.len()) + c.m1_runs.len()) as u64;
                let games = c.policies.iter().fold(methods, |games, p| games.saturating_add(p.game_cost));
                self.episodes.saturating_mul(games)
            });
            work.saturating_add(plays)
        })
    }

    /// Play `policies` (stored ONNX evaders) in every cell of their number of pursuers; each
    /// must play in at least one.
    pub fn play_policies(&mut self, policies: Vec<PlayedPolicy>) -> Result<(), ParamError> {
        check_policy_list(&policies, MAX_EVALUATION_POLICIES)?;
        if policies.is_empty() {
            return Ok(());
        }
        let mut cell_pursuers = std::collections::BTreeSet::new();
        for i in 0..self.cells {
            let input = EvaluateInput { methods: Some(vec![Method::Seek]), ..self.cell_input(i)? };
            cell_pursuers.insert(input.resolve(None, u64::MAX)?.game.pursuers);
        }
        if let Some(p) = policies.iter().find(|p| !cell_pursuers.contains(&p.pursuers)) {
            let cells: Vec<String> = cell_pursuers.iter().map(usize::to_string).collect();
            return Err(ParamError::new(
                "policies",
                format!(
                    "policy {} ({}) plays games of {} pursuers; this study's cells have {}",
                    p.id,
                    p.name,
                    p.pursuers,
                    cells.join(" or ")
                ),
            ));
        }
        self.policies = policies;
        Ok(())
    }

    /// The training parameters of every run the study trains.
    pub fn trained_runs(&self) -> impl Iterator<Item = &TrainParams> {
        self.m1_runs.iter().filter_map(|r| match r {
            M1Run::Trained { params, .. } => Some(&**params),
            M1Run::Stored { .. } => None,
        })
    }

    pub fn progress_total(&self) -> u64 {
        let evaluations: u64 = (0..self.cells).map(|i| self.cell(i).map_or(0, |c| c.evaluation_count() as u64)).sum();
        self.training_progress() + evaluations * self.episodes
    }

    /// The progress units of the study's trainings: each trained run's configured episodes.
    pub fn training_progress(&self) -> u64 {
        self.m1_runs
            .iter()
            .map(|r| match r {
                M1Run::Trained { params, .. } => params.episodes,
                M1Run::Stored { .. } => 0,
            })
            .sum()
    }

    /// Cell `index`'s games (whichever methods play them).
    fn cell_games(&self, index: usize) -> Result<EvaluateParams, ParamError> {
        EvaluateInput { methods: Some(vec![Method::Seek]), ..self.cell_input(index)? }.resolve(None, u64::MAX)
    }

    /// What a study's pictures say of it: its name, then the number of pursuers and the
    /// evader's speed where no cell varies them, and the games each cell plays
    /// ("relay study: N = 4, v_e = 1, 2000 games a cell"), never an internal id.
    pub fn setting_title(&self) -> String {
        let mut parts = Vec::new();
        if let Ok(games) = self.cell_games(0) {
            if !self.vary.contains_key("pursuers") {
                parts.push(format!("N = {}", games.game.pursuers));
            }
            if !self.vary.contains_key("evader_speed") {
                parts.push(format!("v_e = {}", games.game.evader_speed));
            }
        }
        parts.push(format!("{} games a cell", self.episodes));
        format!("{}: {}", self.name, parts.join(", "))
    }

    /// The label of M-1 run `run`'s columns in the study's `episodes.csv`: its learner's
    /// label with its training seed (`m1_seed3`, `m1:net_seed3`), or with the stored weights
    /// it plays (`m1_weights7`).
    pub fn run_label(&self, run: usize) -> String {
        let Some(r) = self.m1_runs.get(run) else { return format!("m1_run{run}") };
        let label = MethodLabel::of(Method::M1, r.learner());
        match r {
            M1Run::Trained { train_seed, .. } => format!("{label}_seed{train_seed}"),
            M1Run::Stored { weights_id, .. } => format!("{label}_weights{weights_id}"),
        }
    }

    /// The columns a stored evaluation of the study gives its cell's rows in `episodes.csv`,
    /// each with the method whose games it reads: the methods without weights, M-1 run
    /// `m1_run`, or the policy it played.
    pub fn evaluation_columns(&self, m1_run: Option<usize>, params: &EvaluateParams) -> Vec<(String, Method)> {
        match (m1_run, params.played_policy()) {
            (_, Some(p)) => vec![(MethodLabel::Policy(p.name.to_string()).to_string(), Method::Policy)],
            (Some(run), None) => vec![(self.run_label(run), Method::M1)],
            (None, None) => params.methods.iter().map(|m| (m.to_string(), *m)).collect(),
        }
    }

    /// Every column label of the study's `episodes.csv`, first met first over its cells (a
    /// cell that does not play one leaves it empty), and the most pursuers of any cell.
    pub fn episode_columns(&self) -> Result<(Vec<String>, usize), ParamError> {
        let (mut labels, mut pursuers) = (Vec::<String>::new(), 0);
        for index in 0..self.cells {
            let plan = self.cell(index)?;
            let mut add = |label: String| {
                if !labels.contains(&label) {
                    labels.push(label);
                }
            };
            if let Some(base) = &plan.base {
                base.methods.iter().for_each(|m| add(m.to_string()));
            }
            plan.m1_runs.iter().for_each(|&r| add(self.run_label(r)));
            plan.policies.iter().for_each(|p| add(MethodLabel::Policy(p.name.to_string()).to_string()));
            pursuers = pursuers.max(self.cell_games(index)?.game.pursuers);
        }
        Ok((labels, pursuers))
    }

    /// The study's trained M-1 runs grouped by learner and training setting (evader speed,
    /// varied `train.*` values), each group with its label (`m1:net`, then the setting where
    /// the study trains several) and its runs, one per seed: what a picture of training over
    /// seeds draws. Stored weights, trained elsewhere, form no group.
    pub fn training_groups(&self) -> Vec<(MethodLabel, String, Vec<usize>)> {
        let mut groups: Vec<(MethodLabel, String, Vec<usize>)> = Vec::new();
        let settings = |run: &M1Run| match run {
            M1Run::Trained { for_evader_speed, train_setting, .. } => {
                let speed = for_evader_speed.map(|v| format!("evader_speed = {v}"));
                let rest = (!train_setting.is_empty()).then(|| super::setting_text(train_setting));
                Some(speed.into_iter().chain(rest).collect::<Vec<_>>().join(", "))
            }
            M1Run::Stored { .. } => None,
        };
        for (index, run) in self.m1_runs.iter().enumerate() {
            let Some(setting) = settings(run) else { continue };
            let label = MethodLabel::of(Method::M1, run.learner());
            match groups.iter_mut().find(|(l, s, _)| *l == label && *s == setting) {
                Some(group) => group.2.push(index),
                None => groups.push((label, setting, vec![index])),
            }
        }
        groups
    }

    /// Every named label of the study's results (its learners and policies), for its palette.
    pub fn named_labels(&self) -> Vec<MethodLabel> {
        let learners = self.m1_runs.iter().map(|r| MethodLabel::of(Method::M1, r.learner()));
        let policies = self.policies.iter().map(|p| MethodLabel::Policy(p.name.to_string()));
        learners.chain(policies).collect()
    }
}
