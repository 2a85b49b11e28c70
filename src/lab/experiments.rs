//! The paper's experiments: named scenarios and the reproduction of Tables I and II.
//!
//! Pure computation over the engine (no I/O); the command line renders the results.

use std::collections::BTreeMap;
use std::ops::ControlFlow;

use std::sync::atomic::{AtomicBool, AtomicU64};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::domain::params::LearnerInput;
use crate::domain::study::{CellResult, M1Run as StudyRun, PolicyModels, RunCost, RunModel, StudyParams};
use crate::engine::episode::InitialConditions;
use crate::engine::evaluation::{EvaluationSpec, Evaluator, BATCH_EPISODES};
use crate::engine::params::{Arena, CaptureCheck, GameSpec, ParamError};
use crate::engine::policy::Method;
use crate::engine::pursuit::PursuitPolicy;
use crate::engine::q::QModel;
use crate::engine::stats::{MethodStats, Spread};
use crate::engine::training::{train, TrainingSpec};

/// A named initial configuration from the paper.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scenario {
    /// Fig. 3: the evader at (4, 4) inside the hull of four pursuers at (5, 4), (3, 4),
    /// (4, 4.3), (4, 3.7). The paper does not give the target; we put it at (8, 8), beyond the
    /// gap between the north and east pursuers.
    Fig3,
}

impl Scenario {
    pub fn initial_conditions(self) -> InitialConditions {
        match self {
            Scenario::Fig3 => InitialConditions {
                evader: [4.0, 4.0],
                pursuers: vec![[5.0, 4.0], [3.0, 4.0], [4.0, 4.3], [4.0, 3.7]],
                target: [8.0, 8.0],
            },
        }
    }
}

impl std::str::FromStr for Scenario {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "fig3" => Ok(Scenario::Fig3),
            _ => Err(format!("unknown scenario '{s}' (expected fig3)")),
        }
    }
}

/// One of the paper's outcome tables.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PaperTable {
    pub name: &'static str,
    /// Evader speed used for training M-1 (the rest of training is the paper's default).
    pub training_evader_speed: f64,
    /// The evaluation game.
    pub evaluation: GameSpec,
    /// The paper's (captured %, reached %) per method.
    pub paper: Vec<(Method, f64, f64)>,
}

/// Tables I and II of the paper.
pub fn paper_tables() -> [PaperTable; 2] {
    [
        PaperTable {
            name: "Table I: v_e = 0.9, N = 5",
            training_evader_speed: 0.9,
            evaluation: GameSpec::paper_table1(),
            paper: vec![(Method::M1, 89.51, 10.49), (Method::M2, 89.84, 10.16), (Method::M3, 89.24, 10.76)],
        },
        PaperTable {
            name: "Table II: v_e = 1, N = 4",
            training_evader_speed: 1.0,
            evaluation: GameSpec::paper_table2(),
            paper: vec![(Method::M1, 2.92, 87.51), (Method::M2, 9.55, 90.45), (Method::M3, 7.36, 92.64)],
        },
    ]
}

/// How to reproduce a table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReproduceSpec {
    /// Evaluation episodes per table.
    pub episodes: u64,
    /// Evaluation seed; training run k uses seed `seed + k`.
    pub seed: u64,
    /// Number of independent training runs for M-1.
    pub train_seeds: u64,
    /// Training episodes per run.
    pub training_episodes: u64,
    /// How training and evaluation games detect capture and arrival.
    #[serde(default)]
    pub capture_check: CaptureCheck,
    /// The arena of the evaluation games (training keeps the paper's open unit arena).
    #[serde(default, skip_serializing_if = "Arena::is_open")]
    pub arena: Arena,
    /// M-1's learner (unset: the paper's).
    #[serde(default, skip_serializing_if = "LearnerInput::is_unset")]
    pub learner: LearnerInput,
}

impl Default for ReproduceSpec {
    fn default() -> Self {
        Self {
            episodes: 1000,
            seed: 0,
            train_seeds: 1,
            training_episodes: 2000,
            capture_check: CaptureCheck::default(),
            arena: Arena::Open,
            learner: LearnerInput::default(),
        }
    }
}

/// M-1 trained with one seed and evaluated.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct M1Run {
    pub training_seed: u64,
    /// The linear weights (zeros for a network, see `q`).
    pub w: [f64; 4],
    /// The learned Q-function of any learner but the paper's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q: Option<QModel>,
    pub converged: bool,
    /// The first episode whose learning rate was below the step-size floor (then a small
    /// |delta w| says the steps vanished, not that the weights converged).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub step_size_vanished_at: Option<u64>,
    pub training_episodes: u64,
    pub stats: MethodStats,
}

/// A reproduced table.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TableResult {
    pub table: PaperTable,
    /// M-2 and M-3 on the evaluation episodes.
    pub baselines: BTreeMap<Method, MethodStats>,
    /// M-1 once per training seed, on the same episodes.
    pub m1_runs: Vec<M1Run>,
    /// Spread over training seeds of M-1's captured / reached / timeout rates.
    pub m1_captured: Spread,
    pub m1_reached: Spread,
    pub m1_timeout: Spread,
}

/// Train M-1 `train_seeds` times and evaluate M-1, M-2 and M-3 on the same episodes.
pub fn reproduce_table(table: &PaperTable, spec: &ReproduceSpec) -> Result<TableResult, ParamError> {
    if spec.train_seeds == 0 {
        return Err(ParamError::new("train_seeds", "must be at least 1"));
    }
    let training = |seed: u64| {
        spec.learner.over(TrainingSpec {
            game: GameSpec {
                evader_speed: table.training_evader_speed,
                capture_check: spec.capture_check,
                ..GameSpec::paper_training()
            },
            episodes: spec.training_episodes,
            seed,
            ..TrainingSpec::paper()
        })
    };
    let evaluation = |methods: Vec<Method>, weights| EvaluationSpec {
        game: GameSpec { capture_check: spec.capture_check, arena: spec.arena, ..table.evaluation.clone() },
        methods,
        episodes: spec.episodes,
        seed: spec.seed,
        pursuit: PursuitPolicy::Relay,
        weights,
        initial_conditions: None,
    };
    // Check everything before spending minutes on it.
    training(spec.seed).checked().map_err(|e| e.within("train"))?;
    let baselines = Evaluator::new(&evaluation(vec![Method::M2, Method::M3], None))?;

    let trained = (0..spec.train_seeds)
        .into_par_iter()
        .map(|k| train(&training(spec.seed + k), |_| {}).map_err(super::training_failed))
        .collect::<Result<Vec<_>, _>>()?;
    let m1_runs = trained
        .into_iter()
        .enumerate()
        .map(|(k, result)| {
            let model = result.q.clone().unwrap_or_else(|| result.w.into());
            let evaluator = Evaluator::new(&evaluation(vec![Method::M1], Some(model)))?;
            let report = evaluator.run(|_| ControlFlow::Continue(()));
            Ok(M1Run {
                training_seed: spec.seed + k as u64,
                w: result.w.0,
                q: result.q,
                converged: result.converged,
                step_size_vanished_at: result.step_size_vanished_at,
                training_episodes: result.episodes,
                stats: report.methods[&Method::M1].clone(),
            })
        })
        .collect::<Result<Vec<_>, ParamError>>()?;
    let baselines = baselines.run(|_| ControlFlow::Continue(())).methods;
    let spread =
        |pick: fn(&MethodStats) -> f64| Spread::of(&m1_runs.iter().map(|r| pick(&r.stats)).collect::<Vec<_>>());
    Ok(TableResult {
        table: table.clone(),
        baselines,
        m1_captured: spread(|s| s.captured.rate),
        m1_reached: spread(|s| s.reached.rate),
        m1_timeout: spread(|s| s.timeout.rate),
        m1_runs,
    })
}

/// One of the paper's tables as a study: its cells the pursuit laws (`--readings`), or one cell
/// with named learners (`--learners`).
#[derive(Clone, Debug, Serialize)]
pub struct ReadingsTable {
    pub table: PaperTable,
    pub spec: StudyParams,
    pub cells: Vec<CellResult>,
}

/// A study of `table`'s game (relay pursuit unless `extra` varies it) with M-1 trained
/// `train_seeds` times at the table's training speed, as the reproduction sets it (its
/// learner included); `extra` adds study fields (`methods`, `vary`, `learners`).
fn table_study(table: &PaperTable, spec: &ReproduceSpec, extra: serde_json::Value) -> Result<StudyParams, ParamError> {
    if spec.train_seeds == 0 {
        return Err(ParamError::new("train_seeds", "must be at least 1"));
    }
    let game = serde_json::to_value(GameSpec {
        capture_check: spec.capture_check,
        arena: spec.arena,
        ..table.evaluation.clone()
    })
    .expect("game specs serialize");
    let mut train = serde_json::json!({
        "seeds": spec.train_seeds,
        "seed": spec.seed,
        "episodes": spec.training_episodes,
        "evader_speed": table.training_evader_speed,
        "capture_check": spec.capture_check,
    });
    if let serde_json::Value::Object(learner) = serde_json::to_value(&spec.learner).expect("learners serialize") {
        train.as_object_mut().expect("an object").extend(learner);
    }
    let mut object = serde_json::Map::new();
    object.insert("name".into(), table.name.into());
    object.insert("episodes".into(), spec.episodes.into());
    object.insert("seed".into(), spec.seed.into());
    object.insert("game".into(), game);
    object.insert("train".into(), train);
    if let serde_json::Value::Object(extra) = extra {
        object.extend(extra);
    }
    crate::domain::study::StudyInput::from_json(object)?.resolve(&[], u64::MAX)
}

/// The study that reads `table` under every pursuit law: M-1 trained `train_seeds` times at
/// the table's training speed, every method plus `seek` on the same games.
pub fn readings_study(table: &PaperTable, spec: &ReproduceSpec) -> Result<StudyParams, ParamError> {
    let laws: Vec<serde_json::Value> = PursuitPolicy::ALL.iter().map(|l| serde_json::json!(l)).collect();
    table_study(table, spec, serde_json::json!({"methods": ["m1", "m2", "m3", "seek"], "vary": {"pursuit": laws}}))
}

/// The study that plays `table` with named `learners` (as a study's `learners` object): each
/// trained `train_seeds` times at the table's training speed (with the reproduction's
/// training episodes unless the learner says otherwise) and playing as `m1:NAME`, beside M-2
/// and M-3 on the same games.
pub fn learners_study(
    table: &PaperTable,
    spec: &ReproduceSpec,
    learners: &serde_json::Map<String, serde_json::Value>,
) -> Result<StudyParams, ParamError> {
    if learners.is_empty() {
        return Err(ParamError::new("learners", "name at least one learner"));
    }
    table_study(table, spec, serde_json::json!({"methods": ["m1", "m2", "m3"], "learners": learners}))
}

/// Both tables, each as the study `study_of` makes of it, run in this process.
fn run_tables(
    study_of: impl Fn(&PaperTable) -> Result<StudyParams, ParamError>,
    mut on_progress: impl FnMut(&str, u64, u64),
) -> Result<Vec<ReadingsTable>, ParamError> {
    paper_tables()
        .into_iter()
        .map(|table| {
            let study = study_of(&table)?;
            let cells = run_study(&study, &PolicyModels::new(), |done, total, phase| {
                on_progress(&format!("{}: {phase}", table.name), done, total)
            })?;
            Ok(ReadingsTable { table, spec: study, cells })
        })
        .collect()
}

/// Tables I and II with every learner beside the paper (`pegq reproduce --learners`).
pub fn reproduce_learners(
    spec: &ReproduceSpec,
    learners: &serde_json::Map<String, serde_json::Value>,
    on_progress: impl FnMut(&str, u64, u64),
) -> Result<Vec<ReadingsTable>, ParamError> {
    run_tables(|table| learners_study(table, spec, learners), on_progress)
}

/// Tables I and II under every pursuit law (`pegq reproduce --readings`).
pub fn reproduce_readings(
    spec: &ReproduceSpec,
    on_progress: impl FnMut(&str, u64, u64),
) -> Result<Vec<ReadingsTable>, ParamError> {
    run_tables(|table| readings_study(table, spec), on_progress)
}

/// Run a whole study in this process (the command line's `pegq study`): M-1's trainings in
/// parallel, then every cell on the pool. The cells come out exactly as the server stores
/// them. `models` are the models of the policies it plays (`StudyParams::play_policies`), by
/// id. `on_progress(done, total, phase)` is called after the trainings and every batch, with
/// what is running ("training M-1", "cell 2/4 (pursuit = relay)").
pub fn run_study(
    params: &StudyParams,
    models: &PolicyModels,
    mut on_progress: impl FnMut(u64, u64, &str),
) -> Result<Vec<CellResult>, ParamError> {
    let total = params.progress_total();
    let trained: Vec<(RunModel, Option<RunCost>)> = params
        .m1_runs
        .par_iter()
        .map(|run| match run {
            StudyRun::Trained { params, .. } => {
                let started = std::time::Instant::now();
                let result = train(params.spec(), |_| {}).map_err(super::training_failed)?;
                let cost = RunCost {
                    episodes: result.episodes,
                    seconds: Some(started.elapsed().as_secs_f64()),
                    converged: result.converged,
                };
                Ok(((None, result.q.unwrap_or_else(|| result.w.into())), Some(cost)))
            }
            StudyRun::Stored { .. } => {
                Ok((run.stored_model().map(|(id, q)| (Some(id), q)).expect("a stored run"), None))
            }
        })
        .collect::<Result<_, ParamError>>()?;
    let (weights, costs): (Vec<_>, Vec<_>) = trained.into_iter().unzip();
    let mut done = params.training_progress();
    on_progress(done, total, "training M-1");
    let mut cells = Vec::with_capacity(params.cells);
    for index in 0..params.cells {
        let plan = params.cell(index)?;
        let planned = plan.evaluations(&weights)?;
        let mut runner = params.cell_runner(&planned, models)?;
        let setting = crate::domain::study::setting_text(&plan.setting);
        let phase = match setting.is_empty() {
            true => format!("cell {}/{}", index + 1, params.cells),
            false => format!("cell {}/{} ({setting})", index + 1, params.cells),
        };
        let never = AtomicBool::new(false);
        let counted = AtomicU64::new(0);
        let mut next = 0;
        while next < params.episodes {
            let end = (next + BATCH_EPISODES).min(params.episodes);
            let batch = runner.run_batch_unless(next..end, &never, &counted).expect("never stopped");
            runner.fold(&batch);
            done += (end - next) * planned.len() as u64;
            on_progress(done, total, &phase);
            next = end;
        }
        let dominated = runner.evaluators()[0].target_dominated();
        let finished = params.finish_cell(&runner, &dominated, &planned, &weights, &vec![None; planned.len()]);
        let cell = CellResult::new(index, plan.setting, true, finished.evaluations, Some(dominated), finished.paired);
        cells.push(cell.with_training(|run| costs[run]));
    }
    crate::domain::study::adjust_holm(&mut cells);
    Ok(cells)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fig3_is_the_papers_configuration() {
        let init = Scenario::Fig3.initial_conditions();
        assert_eq!(init.evader, [4.0, 4.0]);
        assert_eq!(init.pursuers.len(), 4);
        let game = GameSpec { pursuers: 4, ..GameSpec::paper_table2() }.build().unwrap();
        assert!(init.validate(&game).is_ok());
        assert_eq!(init.to_state().outcome(&game), None);
    }

    #[test]
    fn a_small_reproduction_runs_every_method_on_the_same_episodes() {
        let mut table = paper_tables()[1].clone();
        table.evaluation = GameSpec { grid: 2.0, ..table.evaluation };
        let spec = ReproduceSpec { episodes: 12, seed: 5, train_seeds: 2, training_episodes: 30, ..Default::default() };
        let result = reproduce_table(&table, &spec).unwrap();
        assert_eq!(result.m1_runs.len(), 2);
        assert_ne!(result.m1_runs[0].w, result.m1_runs[1].w);
        assert_eq!(result.baselines[&Method::M2].episodes, 12);
        for run in &result.m1_runs {
            assert_eq!(run.stats.episodes, 12);
        }
        assert!(result.m1_captured.min <= result.m1_captured.mean && result.m1_captured.mean <= result.m1_captured.max);
        let zero = ReproduceSpec { train_seeds: 0, ..spec };
        assert_eq!(reproduce_table(&table, &zero).unwrap_err().field, "train_seeds");
    }
}
