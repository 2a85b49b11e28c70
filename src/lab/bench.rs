//! `pegq bench`: the per-stage cost study of the paper (Fig. "matcompare") and whole-episode
//! throughput, measured on states drawn from real games.

use std::ops::ControlFlow;
use std::time::Instant;

pub use crate::charts::DecisionTiming;
use serde::{Deserialize, Serialize};

use crate::engine::dynamics::GameState;
use crate::engine::evaluation::{EvaluationSpec, Evaluator};
use crate::engine::params::{GameSpec, ParamError};
use crate::engine::policy::onnx::{Decode, OnnxModel, OnnxPolicy};
use crate::engine::policy::Method;
use crate::engine::pursuit::PursuitPolicy;
use crate::engine::q::{Activation, QModel};
use crate::engine::rng::{stream, EngineRng, Stream};
use crate::engine::training::{train, QFamily, TrainingSpec};

/// What to measure.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchSpec {
    pub pursuers: Vec<usize>,
    pub methods: Vec<Method>,
    /// Decisions timed per (method, N).
    pub decisions: usize,
    /// Episodes per throughput run (N = 5).
    pub episodes: u64,
    /// What M-1 plays in the cost study: the paper's weights, or any learned Q-function.
    pub weights: QModel,
    pub seed: u64,
    /// Training episodes of each learner in the learner comparison (0: no comparison).
    pub learner_training_episodes: u64,
}

impl BenchSpec {
    pub fn standard(weights: QModel) -> Self {
        Self {
            pursuers: vec![1, 2, 3, 5, 10, 20, 50],
            methods: vec![Method::M1, Method::M2, Method::M3],
            decisions: 2000,
            episodes: 200,
            weights,
            seed: 1,
            learner_training_episodes: 2000,
        }
    }
}

/// The learners compared: the paper's linear Q and a [32, 32] network of each activation.
pub const BENCH_LEARNERS: [(&str, QFamily, Option<Activation>); 3] = [
    ("linear", QFamily::Linear, None),
    ("mlp [32, 32] relu", QFamily::Mlp, Some(Activation::Relu)),
    ("mlp [32, 32] tanh", QFamily::Mlp, Some(Activation::Tanh)),
];

/// One learner's costs: its M-1 decision at N = 5 and a training run in the paper's setting.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LearnerTiming {
    pub learner: String,
    pub decision_median_us: f64,
    pub decision_p90_us: f64,
    pub training_episodes: u64,
    pub training_s: f64,
    /// The training time over the linear learner's.
    pub training_vs_linear: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Throughput {
    pub method: Method,
    pub threads: usize,
    pub stages_per_s: f64,
    pub episodes_per_s: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BenchReport {
    pub decision: Vec<DecisionTiming>,
    pub throughput: Vec<Throughput>,
    #[serde(default)]
    pub learners: Vec<LearnerTiming>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub policies: Vec<PolicyTiming>,
}

/// An ONNX evader's decision (observation, network, decoding) beside M-2's at its N, timed on
/// the same states in the same run, one core.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PolicyTiming {
    pub policy: String,
    pub decode: Decode,
    pub pursuers: usize,
    pub parameters: u64,
    pub median_us: f64,
    pub p90_us: f64,
    pub m2_median_us: f64,
    /// The policy's median over M-2's.
    pub vs_m2: f64,
    /// Decisions whose output was not finite (they would end their games as invalid).
    pub invalid: usize,
}

fn evaluation(pursuers: usize, spec: &BenchSpec, methods: Vec<Method>, episodes: u64) -> EvaluationSpec {
    EvaluationSpec {
        game: GameSpec { pursuers, ..GameSpec::paper_table1() },
        methods,
        episodes,
        seed: spec.seed,
        pursuit: PursuitPolicy::Relay,
        weights: Some(spec.weights.clone()),
        initial_conditions: None,
    }
}

/// `count` stage states of real M-3 games of `game` (every 37th stage, over as many episodes
/// of `seed` as it takes), with the evaluator that played them.
pub fn real_states(game: GameSpec, count: usize, seed: u64) -> Result<(Evaluator, Vec<GameState>), ParamError> {
    let spec = EvaluationSpec {
        game,
        methods: vec![Method::M3],
        episodes: u64::MAX >> 40,
        seed,
        pursuit: PursuitPolicy::Relay,
        weights: None,
        initial_conditions: None,
    };
    let evaluator = Evaluator::new(&spec)?;
    let mut states = Vec::with_capacity(count);
    let mut index = 0;
    while states.len() < count {
        let t = evaluator.play(Method::M3, index, true).trajectory.expect("recorded");
        index += 1;
        states.extend((0..t.actions.len()).step_by(37).map(|k| t.state_at(k)));
    }
    states.truncate(count);
    Ok((evaluator, states))
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// The median and 90th percentile of one decision of `method` (playing `weights`) on every
/// state, in microseconds.
fn time_decisions(
    evaluator: &Evaluator,
    states: &[GameState],
    method: Method,
    weights: &QModel,
    seed: u64,
) -> Result<(f64, f64), ParamError> {
    let mut policy = method.policy(Some(weights))?;
    let game = evaluator.game();
    Ok(time_each(states, seed, |s, rng| {
        std::hint::black_box(policy.decide(game, s, rng));
    }))
}

/// The median and 90th percentile of `decide` on every state, in microseconds.
fn time_each(states: &[GameState], seed: u64, mut decide: impl FnMut(&GameState, &mut EngineRng)) -> (f64, f64) {
    let mut rng = stream(seed, 0, Stream::Actions);
    // Warm caches and branch predictors.
    for s in states.iter().take(200) {
        decide(s, &mut rng);
    }
    let mut micros: Vec<f64> = states
        .iter()
        .map(|s| {
            let started = Instant::now();
            decide(std::hint::black_box(s), &mut rng);
            started.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    micros.sort_by(f64::total_cmp);
    (quantile(&micros, 0.5), quantile(&micros, 0.9))
}

/// Time `model`'s decision and M-2's on `decisions` real states of the model's N.
pub fn policy_timing(name: &str, model: &OnnxModel, decisions: usize, seed: u64) -> Result<PolicyTiming, ParamError> {
    let pursuers = model.pursuers();
    let (evaluator, states) = real_states(GameSpec { pursuers, ..GameSpec::paper_table1() }, decisions, seed)?;
    let game = evaluator.game();
    let mut policy = OnnxPolicy::new(model.clone());
    let (median_us, p90_us) = time_each(&states, seed, |s, rng| {
        std::hint::black_box(policy.try_decide(game, s, rng));
    });
    let mut rng = stream(seed, 0, Stream::Actions);
    let invalid = states.iter().filter(|s| policy.try_decide(game, s, &mut rng).is_none()).count();
    let mut m2 = Method::M2.policy(None)?;
    let (m2_median_us, _) = time_each(&states, seed, |s, rng| {
        std::hint::black_box(m2.decide(game, s, rng));
    });
    Ok(PolicyTiming {
        policy: name.to_string(),
        decode: model.decode(),
        pursuers,
        parameters: model.parameters(),
        median_us,
        p90_us,
        m2_median_us,
        vs_m2: median_us / m2_median_us,
        invalid,
    })
}

/// Time one decision of each method on every state, one core.
pub fn decision_timings(spec: &BenchSpec) -> Result<Vec<DecisionTiming>, ParamError> {
    let mut out = Vec::new();
    for &n in &spec.pursuers {
        let (evaluator, states) =
            real_states(GameSpec { pursuers: n, ..GameSpec::paper_table1() }, spec.decisions, spec.seed)?;
        for &method in &spec.methods {
            let (median_us, p90_us) = time_decisions(&evaluator, &states, method, &spec.weights, spec.seed)?;
            out.push(DecisionTiming { method, pursuers: n, median_us, p90_us });
        }
    }
    Ok(out)
}

/// Each of [`BENCH_LEARNERS`] trained in the paper's setting (seed 0, the paper's schedule)
/// and timed, then its M-1 decision timed at N = 5, one core.
pub fn learner_timings(spec: &BenchSpec) -> Result<Vec<LearnerTiming>, ParamError> {
    if spec.learner_training_episodes == 0 {
        return Ok(Vec::new());
    }
    let (evaluator, states) =
        real_states(GameSpec { pursuers: 5, ..GameSpec::paper_table1() }, spec.decisions, spec.seed)?;
    let mut out: Vec<LearnerTiming> = Vec::new();
    for (name, q, activation) in BENCH_LEARNERS {
        let training = TrainingSpec {
            episodes: spec.learner_training_episodes,
            max_episodes: Some(spec.learner_training_episodes),
            q,
            hidden: activation.map(|_| vec![32, 32]),
            activation,
            ..TrainingSpec::paper()
        };
        let started = Instant::now();
        let result = train(&training, |_| {}).map_err(super::training_failed)?;
        let training_s = started.elapsed().as_secs_f64();
        let model = result.q.unwrap_or_else(|| result.w.into());
        let (decision_median_us, decision_p90_us) = time_decisions(&evaluator, &states, Method::M1, &model, spec.seed)?;
        let linear_s = out.first().map_or(training_s, |l| l.training_s);
        out.push(LearnerTiming {
            learner: name.to_string(),
            decision_median_us,
            decision_p90_us,
            training_episodes: result.episodes,
            training_s,
            training_vs_linear: training_s / linear_s,
        });
    }
    Ok(out)
}

/// Whole episodes per second at N = 5 on 1 thread and on all cores.
pub fn throughput(spec: &BenchSpec) -> Result<Vec<Throughput>, ParamError> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut thread_counts = vec![1];
    if cores > 1 {
        thread_counts.push(cores);
    }
    let mut out = Vec::new();
    for &method in &spec.methods {
        let evaluator = Evaluator::new(&evaluation(5, spec, vec![method], spec.episodes))?;
        for &threads in &thread_counts {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("a thread pool");
            let started = Instant::now();
            let mut stages = 0u64;
            pool.install(|| {
                evaluator.run(|batch| {
                    stages += batch.iter().map(|r| u64::from(r.stages)).sum::<u64>();
                    ControlFlow::Continue(())
                })
            });
            let seconds = started.elapsed().as_secs_f64();
            out.push(Throughput {
                method,
                threads,
                stages_per_s: stages as f64 / seconds,
                episodes_per_s: spec.episodes as f64 / seconds,
            });
        }
    }
    Ok(out)
}

pub fn run(spec: &BenchSpec) -> Result<BenchReport, ParamError> {
    Ok(BenchReport {
        decision: decision_timings(spec)?,
        throughput: throughput(spec)?,
        learners: learner_timings(spec)?,
        policies: Vec::new(),
    })
}

/// The report as text tables.
pub fn render(report: &BenchReport) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let methods: Vec<Method> = {
        let mut m: Vec<Method> = report.decision.iter().map(|d| d.method).collect();
        m.sort();
        m.dedup();
        m
    };
    let _ =
        writeln!(out, "Decision time (build the payoff matrix + solve the game), microseconds, one core, arena 10:");
    let _ = write!(out, "{:>5}", "N");
    for m in &methods {
        let _ = write!(out, "{:>14}{:>8}", format!("{} median", m.label()), "p90");
    }
    out.push('\n');
    let mut ns: Vec<usize> = report.decision.iter().map(|d| d.pursuers).collect();
    ns.dedup();
    for n in ns {
        let _ = write!(out, "{n:>5}");
        for m in &methods {
            match report.decision.iter().find(|d| d.pursuers == n && d.method == *m) {
                Some(d) => {
                    let _ = write!(out, "{:>14.2}{:>8.2}", d.median_us, d.p90_us);
                }
                None => {
                    let _ = write!(out, "{:>14}{:>8}", "-", "-");
                }
            }
        }
        out.push('\n');
    }
    let _ = writeln!(out, "\nWhole episodes, N = 5, arena 10:");
    let _ = writeln!(out, "{:>8}{:>9}{:>14}{:>14}", "method", "threads", "stages/s", "episodes/s");
    for t in &report.throughput {
        let _ =
            writeln!(out, "{:>8}{:>9}{:>14.0}{:>14.1}", t.method.label(), t.threads, t.stages_per_s, t.episodes_per_s);
    }
    if let Some(first) = report.learners.first() {
        let _ = writeln!(
            out,
            "\nLearners: M-1's decision at N = 5 (microseconds, one core) and a {}-episode training run in the paper's setting:",
            first.training_episodes
        );
        let _ = writeln!(out, "{:>20}{:>10}{:>8}{:>12}{:>12}", "learner", "median", "p90", "training s", "vs linear");
        for l in &report.learners {
            let _ = writeln!(
                out,
                "{:>20}{:>10.2}{:>8.2}{:>12.3}{:>11.1}x",
                l.learner, l.decision_median_us, l.decision_p90_us, l.training_s, l.training_vs_linear
            );
        }
    }
    for p in &report.policies {
        let _ = writeln!(
            out,
            "\nPolicy {} ({}, N = {}, {} parameters): median {:.2} us, p90 {:.2} us; M-2 median {:.2} us on the same states: {:.2}x{}",
            p.policy,
            p.decode,
            p.pursuers,
            p.parameters,
            p.median_us,
            p.p90_us,
            p.m2_median_us,
            p.vs_m2,
            if p.invalid > 0 { format!("; {} decisions without a finite output", p.invalid) } else { String::new() }
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::q::QWeights;

    #[test]
    fn a_small_bench_covers_every_method_and_size() {
        let spec = BenchSpec {
            pursuers: vec![1, 3],
            methods: vec![Method::M1, Method::M2, Method::M3],
            decisions: 50,
            episodes: 4,
            weights: QWeights([1.0, 1.0, 1.0, 1.0]).into(),
            seed: 0,
            learner_training_episodes: 5,
        };
        let report = run(&spec).unwrap();
        assert_eq!(report.decision.len(), 6);
        assert!(report.decision.iter().all(|d| d.median_us > 0.0 && d.p90_us >= d.median_us));
        assert!(report.throughput.iter().all(|t| t.stages_per_s > 0.0 && t.episodes_per_s > 0.0));
        assert_eq!(report.learners.len(), 3);
        assert!(report.learners.iter().all(|l| l.decision_median_us > 0.0 && l.training_s > 0.0));
        assert_eq!(report.learners[0].training_vs_linear, 1.0);
        let text = render(&report);
        assert!(text.contains("M-2 median") && text.contains("stages/s"), "{text}");
        assert!(text.contains("mlp [32, 32] tanh") && text.contains("vs linear"), "{text}");
        let json = serde_json::to_value(&report).unwrap();
        assert_eq!(json["decision"][0]["method"], "m1");
        assert!(json["throughput"][0]["threads"].as_u64().unwrap() >= 1);
    }
}
