//! Criterion benchmarks of the engine's hot paths: `cargo bench --bench engine`.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use pegq::engine::dynamics::GameState;
use pegq::engine::geometry::Vec2;
use pegq::engine::params::{Game, GameSpec};
use pegq::engine::policy::m1::M1Policy;
use pegq::engine::policy::{EvaderPolicy, Method};
use pegq::engine::q::{Activation, Mlp, MlpScratch, QFunction, QModel, QWeights};
use pegq::engine::rng::{stream, Stream};
use pegq::engine::solver::{exact, lp, GameSolver, PayoffMatrix};
use pegq::engine::time_metrics::{phi_a, phi_c};
use pegq::engine::training::{train, QFamily, TrainingSpec};
use rand::Rng;

/// Stage states sampled from real games in arena 10.
fn real_states(pursuers: usize) -> (Game, Vec<GameState>) {
    let (evaluator, states) =
        pegq::lab::bench::real_states(GameSpec { pursuers, ..GameSpec::paper_table1() }, 400, 1).unwrap();
    (evaluator.game().clone(), states)
}

fn time_metric(c: &mut Criterion) {
    let e = Vec2::new(4.0, 4.0);
    let p = Vec2::new(5.0, 4.3);
    c.bench_function("phi_c", |b| b.iter(|| phi_c(black_box(e), black_box(p), 0.9, 1.0, 0.01)));
    let u = Vec2::new(0.6, 0.8);
    c.bench_function("phi_a", |b| b.iter(|| phi_a(black_box(e), black_box(p), black_box(u), 0.9, 1.0, 0.01)));
}

fn solvers(c: &mut Criterion) {
    let m24 = [[0.3, 1.2, 0.9, -0.4], [1.1, 0.2, 0.5, 0.8]];
    c.bench_function("solve 2x4 exact", |b| b.iter(|| exact::solve_2xn(black_box(&m24))));
    let m = PayoffMatrix::new(2, 4, m24.concat()).unwrap();
    c.bench_function("solve 2x4 clarabel", |b| b.iter(|| lp::solve_lp(black_box(&m)).unwrap()));
    let mut rng = stream(5, 0, Stream::Actions);
    let data: Vec<f64> = (0..30).map(|_| rand::Rng::random::<f64>(&mut rng)).collect();
    let m65 = PayoffMatrix::new(6, 5, data).unwrap();
    c.bench_function("solve 6x5 clarabel", |b| b.iter(|| lp::solve_lp(black_box(&m65)).unwrap()));
    let mut solver = GameSolver::default();
    c.bench_function("solve 6x5 simplex", |b| b.iter(|| solver.solve(black_box(&m65)).unwrap()));
}

fn decisions(c: &mut Criterion) {
    let weights: QModel = QWeights([1.05, 4.1, 3.25, 1.47]).into();
    for pursuers in [1, 5, 20] {
        let (game, states) = real_states(pursuers);
        for method in [Method::M1, Method::M2, Method::M3] {
            if method != Method::M1 && pursuers == 1 {
                continue;
            }
            let mut policy = method.policy(Some(&weights)).unwrap();
            let mut rng = stream(9, 0, Stream::Actions);
            let mut k = 0;
            c.bench_function(&format!("{} decision N={pursuers}", method.label()), |b| {
                b.iter(|| {
                    k = (k + 1) % states.len();
                    policy.decide(&game, black_box(&states[k]), &mut rng)
                })
            });
        }
    }
}

/// A network of hidden [32, 32], as M-1 plays it.
fn network_model(activation: Activation) -> QModel {
    let net = Mlp::new(&[32, 32], activation, &mut stream(1, 1, Stream::Weights)).unwrap();
    QModel { q: QFunction::Mlp(net), scaler: None, pursuers_in_env: false }
}

/// M-1 with a network: the decision per stage (8 forward passes and the 2 x 4 game), and one
/// forward pass and one gradient alone.
fn network(c: &mut Criterion) {
    for activation in [Activation::Tanh, Activation::Relu] {
        let name = format!("{activation:?}").to_lowercase();
        for pursuers in [1, 5, 20] {
            let (game, states) = real_states(pursuers);
            let mut policy = M1Policy::with_model(network_model(activation));
            let mut rng = stream(9, 0, Stream::Actions);
            let mut k = 0;
            c.bench_function(&format!("M-1 mlp[32,32] {name} decision N={pursuers}"), |b| {
                b.iter(|| {
                    k = (k + 1) % states.len();
                    policy.decide(&game, black_box(&states[k]), &mut rng)
                })
            });
        }
        let QFunction::Mlp(net) = network_model(activation).q else { unreachable!() };
        let mut scratch = MlpScratch::default();
        let x = [0.3, 0.7, 0.2, 0.9];
        c.bench_function(&format!("mlp[32,32] {name} forward"), |b| b.iter(|| net.value(black_box(&x), &mut scratch)));
        let mut gradient = vec![0.0; net.params().len()];
        c.bench_function(&format!("mlp[32,32] {name} forward and gradient"), |b| {
            b.iter(|| net.value_and_gradient(black_box(&x), &mut scratch, &mut gradient))
        });
    }
}

/// The same [32, 32] forward pass by nalgebra's dynamic matrices (preallocated, `gemv`), as a
/// measured alternative to the hand-written loops (docs/performance.md).
fn network_by_nalgebra(c: &mut Criterion) {
    use nalgebra::{DMatrix, DVector};
    let mut rng = stream(1, 1, Stream::Weights);
    let mut uniform = |rows: usize, cols: usize| DMatrix::from_fn(rows, cols, |_, _| rng.random_range(-0.3..0.3));
    let (w1, w2, w3) = (uniform(32, 4), uniform(32, 32), uniform(1, 32));
    let (b1, b2) = (DVector::<f64>::zeros(32), DVector::<f64>::zeros(32));
    let x = DVector::from_vec(vec![0.3, 0.7, 0.2, 0.9]);
    let (mut h1, mut h2, mut out) = (DVector::<f64>::zeros(32), DVector::<f64>::zeros(32), DVector::<f64>::zeros(1));
    c.bench_function("mlp[32,32] relu forward, nalgebra gemv", |b| {
        b.iter(|| {
            h1.copy_from(&b1);
            h1.gemv(1.0, &w1, black_box(&x), 1.0);
            h1.apply(|v| *v = v.max(0.0));
            h2.copy_from(&b2);
            h2.gemv(1.0, &w2, &h1, 1.0);
            h2.apply(|v| *v = v.max(0.0));
            out.gemv(1.0, &w3, &h2, 0.0);
            out[0]
        })
    });
}

fn training(c: &mut Criterion) {
    let mut group = c.benchmark_group("training");
    group.sample_size(10);
    group.bench_function("paper 2000 episodes", |b| {
        b.iter(|| train(black_box(&TrainingSpec { seed: 1, ..TrainingSpec::paper() }), |_| {}).unwrap())
    });
    // 2000 episodes with a network (a learning rate that does not vanish at once, so the run
    // does the work a network's would; capped at 2000, where |delta theta| has not met tol).
    let mlp = TrainingSpec {
        seed: 1,
        q: QFamily::Mlp,
        alpha: 0.01,
        alpha_decay: 0.999,
        max_episodes: Some(2000),
        ..TrainingSpec::paper()
    };
    group.bench_function("mlp[32,32] 2000 episodes", |b| b.iter(|| train(black_box(&mlp), |_| {}).unwrap()));
    group.finish();
}

/// A study cell against the plain evaluations it stands for, on one batch of the same games:
/// the cell's bookkeeping (paired counts) must cost little next to the games.
fn study_cell(c: &mut Criterion) {
    use std::collections::BTreeMap;
    use std::sync::atomic::{AtomicBool, AtomicU64};

    use pegq::engine::evaluation::{fold, EvaluationSpec, Evaluator, BATCH_EPISODES};
    use pegq::engine::pursuit::PursuitPolicy;
    use pegq::engine::study::CellRunner;

    let spec = |methods: Vec<Method>, weights| EvaluationSpec {
        game: GameSpec { pursuers: 3, grid: 5.0, ..GameSpec::paper_table1() },
        methods,
        episodes: BATCH_EPISODES,
        seed: 3,
        pursuit: PursuitPolicy::Relay,
        weights,
        initial_conditions: None,
    };
    let specs = [
        spec(vec![Method::M2, Method::M3, Method::Seek], None),
        spec(vec![Method::M1], Some(QWeights([1.05, 4.1, 3.25, 1.47]).into())),
    ];
    let evaluators: Vec<Evaluator> = specs.iter().map(|s| Evaluator::new(s).unwrap()).collect();
    let mut group = c.benchmark_group("study cell, one batch of 1024 games");
    group.sample_size(10);
    group.bench_function("two evaluations", |b| {
        b.iter(|| {
            for e in &evaluators {
                let mut acc = BTreeMap::new();
                fold(&mut acc, &e.run_batch(0..BATCH_EPISODES));
                black_box(acc);
            }
        })
    });
    group.bench_function("one cell of the two", |b| {
        b.iter(|| {
            let mut cell = CellRunner::new(&specs).unwrap();
            let batch = cell.run_batch_unless(0..BATCH_EPISODES, &AtomicBool::new(false), &AtomicU64::new(0)).unwrap();
            cell.fold(&batch);
            black_box(cell.paired().len())
        })
    });
    group.finish();
}

criterion_group!(benches, time_metric, solvers, decisions, network, network_by_nalgebra, training, study_cell);
criterion_main!(benches);
