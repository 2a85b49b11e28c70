use super::*;
use crate::domain::EvaluationId;
use crate::engine::dynamics::Outcome;
use crate::engine::params::ParamError;
use serde_json::json;

fn input(value: Value) -> Result<StudyInput, ParamError> {
    StudyInput::from_json(value.as_object().unwrap().clone())
}

#[test]
fn the_issue_example_plans_eight_cells_and_ten_trainings() {
    let study = input(json!({"name": "readings", "episodes": 1000, "seed": 7, "methods": ["m1", "m2", "m3", "seek"],
        "game": {"grid": 10}, "vary": {"pursuers": [4, 5], "evader_speed": [0.9, 1.0],
        "pursuit": ["relay", "relay_intercept"]}, "train": {"seeds": 5}}))
    .unwrap();
    let params = study.resolve(&[], u64::MAX).unwrap();
    assert_eq!(params.cells, 8);
    // Five seeds at each of the two evader speeds.
    assert_eq!(params.m1_runs.len(), 10);
    let cell = params.cell(5).unwrap();
    // Name order, the last fastest: evader_speed, pursuers, pursuit.
    assert_eq!(
        Value::Object(cell.setting.clone()),
        json!({"evader_speed": 1.0, "pursuers": 4, "pursuit": "relay_intercept"})
    );
    let base = cell.base.as_ref().unwrap();
    assert_eq!(base.methods, vec![Method::M2, Method::M3, Method::Seek]);
    assert_eq!((base.game.pursuers, base.game.evader_speed, base.game.grid), (4, 1.0, 10.0));
    assert_eq!(base.game.max_time, Some(crate::engine::params::default_max_time(10.0, 1.0)));
    assert_eq!((base.episodes, base.seed), (1000, 7));
    assert_eq!(cell.m1_runs, vec![5, 6, 7, 8, 9]);
    for &r in &cell.m1_runs {
        match &params.m1_runs[r] {
            M1Run::Trained { params, for_evader_speed, .. } => {
                assert_eq!(params.game.evader_speed, 1.0);
                assert_eq!(*for_evader_speed, Some(1.0));
                assert_eq!((params.game.pursuers, params.game.grid, params.episodes), (3, 1.0, 2000));
            }
            other => panic!("{other:?}"),
        }
    }
    assert_eq!(params.progress_total(), 10 * 2000 + 8 * 6 * 1000);
    // The stored form round-trips.
    let json = serde_json::to_value(&params).unwrap();
    assert_eq!(serde_json::from_value::<StudyParams>(json).unwrap(), params);
}

#[test]
fn bad_studies_name_the_field() {
    let cases = [
        (json!({"vary": {"methods": [["m2"]]}}), "vary.methods"),
        (json!({"vary": {"pursuers": []}}), "vary.pursuers"),
        (json!({"vary": {"pursuers": [3, 0]}, "methods": ["m2"]}), "vary.pursuers"),
        (json!({"game": {"gird": 3}}), "game.gird"),
        (json!({"train": {"gama": 0.5}}), "train.gama"),
        (json!({"train": {"seeds": 0}}), "train.seeds"),
        (json!({"train": {"gamma": 2}}), "train.gamma"),
        (json!({"methods": ["m2"], "train": {"seeds": 2}}), "train"),
        (json!({"weights_ids": [1], "train": {"seeds": 2}}), "weights_ids"),
        (json!({"vary": {"grid": (1..=40).collect::<Vec<_>>(), "pursuers": (1..=30).collect::<Vec<_>>()}}), "vary"),
        (json!({"colour": 1}), "colour"),
    ];
    for (value, field) in cases {
        let err = input(value.clone()).and_then(|s| s.resolve(&[], u64::MAX)).unwrap_err();
        assert_eq!(err.field, field, "{value}: {err}");
    }
}

#[test]
fn studies_the_store_or_the_results_cannot_hold_are_refused() {
    let cases = [
        (json!({"vary": {"pursuers": [3, null]}, "methods": ["m2"]}), "vary.pursuers"),
        (json!({"vary": {"grid": [4, 5, 4]}, "methods": ["m2"]}), "vary.grid"),
        (json!({"vary": {"pursuit": ["relay", "relay"]}, "methods": ["m2"]}), "vary.pursuit"),
        (json!({"name": "a\u{0}b", "methods": ["m2"]}), "name"),
        (json!({"name": "line\nbreak", "methods": ["m2"]}), "name"),
    ];
    for (value, field) in cases {
        let err = input(value.clone()).and_then(|s| s.resolve(&[], u64::MAX)).unwrap_err();
        assert_eq!(err.field, field, "{value}: {err}");
    }
    let twice = input(json!({"methods": ["m1", "m2"], "weights_ids": [3, 3], "episodes": 10})).unwrap();
    let stored =
        [(WeightsId(3), QWeights([1.0; 4]).into(), Some(0)), (WeightsId(3), QWeights([1.0; 4]).into(), Some(0))];
    assert_eq!(twice.resolve(&stored, u64::MAX).unwrap_err().field, "weights_ids");
    // M-1 alone is a study too.
    let alone = input(json!({"methods": ["m1"], "episodes": 10, "train": {"seeds": 2}})).unwrap();
    let params = alone.resolve(&[], u64::MAX).unwrap();
    assert_eq!((params.methods.clone(), params.m1_runs.len()), (vec![Method::M1], 2));
    assert!(params.cell(0).unwrap().base.is_none());
}

#[test]
fn stored_weights_serve_every_cell_and_csv_quotes_lists() {
    let study = input(json!({"methods": ["m1", "m2"], "weights_ids": [3, 4], "episodes": 10,
        "vary": {"pursuer_speeds": [[1.0, 1.2], [1.1, 1.1]], "pursuers": [2]}}))
    .unwrap();
    let stored =
        [(WeightsId(3), QWeights([1.0; 4]).into(), Some(0)), (WeightsId(4), QWeights([2.0; 4]).into(), Some(1))];
    let params = study.resolve(&stored, u64::MAX).unwrap();
    assert_eq!(params.cell(1).unwrap().m1_runs, vec![0, 1]);
    let stats = crate::engine::stats::StatsAccumulator::default().stats();
    let evaluations = vec![CellEvaluation {
        learner: None,
        evaluation_id: Some(EvaluationId(9)),
        methods: vec![Method::M2],
        weights_id: None,
        train_seed: None,
        trained_evader_speed: None,
        policy_id: None,
        policy: None,
        m1_run: None,
        stats: [(Method::M2, stats)].into_iter().collect(),
    }];
    let cell = CellResult::new(1, params.setting(1), true, evaluations, None, vec![]);
    let csv = cells_csv(&params.vary, &[cell]);
    let lines: Vec<&str> = csv.lines().collect();
    assert!(lines[0].starts_with("cell,pursuer_speeds,pursuers,method,"), "{}", lines[0]);
    assert!(lines[1].starts_with("1,\"[1.1,1.1]\",2,m2,,,9,0,"), "{}", lines[1]);
    assert_eq!(lines[0].split(',').count(), lines[1].replace("\"[1.1,1.1]\"", "x").split(',').count());
}

#[test]
fn learners_and_training_sweeps_plan_a_run_per_learner_setting_and_seed() {
    let study = input(json!({"methods": ["m1", "m2"], "episodes": 10,
        "learners": {"linear": {}, "mlp": {"q": "mlp", "hidden": [8]}},
        "train": {"seeds": 2, "episodes": 20}, "vary": {"train.capture_radius": [0.01, 0.05], "pursuers": [2, 3]}}))
    .unwrap();
    let params = study.resolve(&[], u64::MAX).unwrap();
    assert_eq!(params.cells, 4);
    // 2 learners x 2 training settings x 2 seeds (one evader speed).
    assert_eq!(params.m1_runs.len(), 8);
    let cell = params.cell(1).unwrap();
    assert_eq!(Value::Object(cell.setting.clone()), json!({"pursuers": 2, "train.capture_radius": 0.05}));
    // The training setting trains M-1; the cell's games keep the evaluation's capture radius.
    assert_eq!(cell.base.as_ref().unwrap().game.capture_radius, 0.01);
    assert_eq!(cell.m1_runs.len(), 4);
    for &r in &cell.m1_runs {
        let M1Run::Trained { params: train, learner, train_seed, .. } = &params.m1_runs[r] else { panic!() };
        assert_eq!(train.game.capture_radius, 0.05);
        assert_eq!(train.episodes, 20);
        let is_mlp = train.q == crate::engine::training::QFamily::Mlp;
        assert_eq!(is_mlp, learner.as_deref() == Some("mlp"), "run {r}: {learner:?}");
        assert!(*train_seed < 2);
    }
    // Each learner is compared with the other on the runs of the same seed.
    let weights: Vec<_> = params.m1_runs.iter().map(|_| (None, QWeights([1.0; 4]).into())).collect();
    let planned = cell.evaluations(&weights).unwrap();
    let pairs = params.m1_pairs(&planned);
    assert_eq!(pairs.len(), 2);
    for (i, j) in pairs {
        let run = |k: usize| &params.m1_runs[planned[k].0.unwrap()];
        assert_eq!(run(i).train_seed(), run(j).train_seed());
        assert_ne!(run(i).learner(), run(j).learner());
    }
    assert_eq!(method_label(Method::M1, Some("mlp")), "m1:mlp");
    assert_eq!(display_label("m1:mlp"), "M-1:mlp");
    let json = serde_json::to_value(&params).unwrap();
    assert_eq!(serde_json::from_value::<StudyParams>(json).unwrap(), params);

    let cases = [
        (json!({"learners": {"a b": {}}}), "learners.a b"),
        (json!({"learners": {"x": {"seed": 3}}}), "learners.x"),
        (json!({"learners": {"x": {"hidden": [8]}}}), "learners.x.hidden"),
        (json!({"learners": {"x": {"colour": 1}}}), "learners.x.colour"),
        (json!({"learners": {"x": {}}, "methods": ["m2"]}), "learners"),
        (json!({"vary": {"train.seed": [1, 2]}}), "vary.train.seed"),
        (json!({"vary": {"train.gird": [1, 2]}}), "vary.train.gird"),
        (json!({"vary": {"train.capture_radius": [0.01, -1.0]}}), "vary.train.capture_radius"),
        (json!({"vary": {"train.episodes": [10]}, "methods": ["m2"]}), "vary"),
        (json!({"vary": {"train.episodes": [10]}, "methods": ["m1"], "weights_ids": [3]}), "weights_ids"),
    ];
    for (value, field) in cases {
        let stored = [(WeightsId(3), QWeights([1.0; 4]).into(), Some(0))];
        let err = input(value.clone()).and_then(|s| s.resolve(&stored, u64::MAX)).unwrap_err();
        assert_eq!(err.field, field, "{value}: {err}");
    }
}

#[test]
fn the_weight_vector_limit_counts_and_names_every_factor() {
    // 2 learners x 3 training settings x 2 evader speeds x 20 seeds = 240.
    let study = json!({"episodes": 10, "methods": ["m1"], "vary": {"evader_speed": [0.9, 1.0],
        "train.gamma": [0.5, 0.7, 0.9]}, "learners": {"a": {}, "b": {"alpha": 0.05}}, "train": {"seeds": 20}});
    let err = input(study).and_then(|s| s.resolve(&[], u64::MAX)).unwrap_err();
    assert_eq!(err.field, "train.seeds");
    assert_eq!(
        err.message,
        "240 weight vectors (2 learner(s) x 3 setting(s) of the varied train.* values x up to 2 evader speed(s) x 20 \
         training seed(s)) exceed the limit of 200"
    );
    // A billion seeds are counted, not built.
    let many = json!({"episodes": 10, "methods": ["m1"], "train": {"seeds": 1_000_000_000u64}});
    let err = input(many).and_then(|s| s.resolve(&[], u64::MAX)).unwrap_err();
    assert!(err.message.starts_with("1000000000 weight vectors (1 learner(s) x 1 setting(s)"), "{err}");
    // 200 fit.
    let fits =
        json!({"episodes": 10, "methods": ["m1"], "vary": {"evader_speed": [0.9, 1.0]}, "train": {"seeds": 100}});
    assert_eq!(input(fits).unwrap().resolve(&[], u64::MAX).unwrap().m1_runs.len(), 200);
}

fn policy(id: i64, name: &str, pursuers: usize, game_cost: u64) -> crate::domain::policy::PlayedPolicy {
    crate::domain::policy::PlayedPolicy {
        id: crate::domain::PolicyId(id),
        name: name.parse().unwrap(),
        game_cost,
        pursuers,
    }
}

#[test]
fn a_policy_plays_in_the_cells_of_its_number_of_pursuers_after_the_others() {
    let study = input(json!({"episodes": 100, "methods": ["m1", "m2"], "vary": {"pursuers": [3, 5]},
        "train": {"seeds": 2, "episodes": 10}}))
    .unwrap();
    let mut params = study.resolve(&[], u64::MAX).unwrap();
    let work_without = params.work();
    params.play_policies(vec![policy(7, "ppo", 5, 3), policy(8, "sac", 5, 1)]).unwrap();
    let (three, five) = (params.cell(0).unwrap(), params.cell(1).unwrap());
    assert!(three.policies.is_empty());
    assert_eq!(five.policies.iter().map(|p| p.id.0).collect::<Vec<_>>(), [7, 8]);
    assert_eq!((three.evaluation_count(), five.evaluation_count()), (3, 5));
    // Each policy's game counts at its cost, in the one cell it plays.
    assert_eq!(params.work(), work_without + 100 * (3 + 1));
    let weights: Vec<RunModel> = (0..2).map(|_| (None, QWeights([1.0; 4]).into())).collect();
    let planned = five.evaluations(&weights).unwrap();
    let played: Vec<_> = planned.iter().map(|(run, p)| (*run, p.played_policy().map(|p| p.id.0))).collect();
    assert_eq!(played, [(None, None), (Some(0), None), (Some(1), None), (None, Some(7)), (None, Some(8))]);
    let base = &planned[0].1;
    for (_, p) in &planned[3..] {
        assert_eq!(
            (p.methods.as_slice(), p.spec().seed, p.spec().episodes),
            ([Method::Policy].as_slice(), base.seed, 100)
        );
        assert_eq!(p.game, base.game);
    }
    // The stored form keeps them.
    let json = serde_json::to_value(&params).unwrap();
    assert_eq!(json["policies"][1]["name"], "sac");
    assert_eq!(serde_json::from_value::<StudyParams>(json).unwrap(), params);
}

#[test]
fn a_policy_that_plays_in_no_cell_or_twice_is_refused() {
    let study = input(json!({"methods": ["m2"], "vary": {"pursuers": [3, 5]}})).unwrap();
    let mut params = study.resolve(&[], u64::MAX).unwrap();
    let e = params.play_policies(vec![policy(2, "four", 4, 1)]).unwrap_err();
    assert_eq!(e.field, "policies");
    assert!(e.message.contains("plays games of 4 pursuers; this study's cells have 3 or 5"), "{e}");
    let e = params.play_policies(vec![policy(2, "a", 3, 1), policy(2, "a", 3, 1)]).unwrap_err();
    assert!(e.message.contains("listed more than once"), "{e}");
    assert!(params.policies.is_empty());
}

fn evaluation_of(
    method: Method,
    learner: Option<&str>,
    seed: Option<u64>,
    captured: u64,
    episodes: u64,
) -> CellEvaluation {
    let mut acc = crate::engine::stats::StatsAccumulator::default();
    for i in 0..episodes {
        acc.add(if i < captured { Outcome::Captured } else { Outcome::Reached }, 10, 1.0);
    }
    CellEvaluation {
        evaluation_id: None,
        methods: vec![method],
        weights_id: None,
        learner: learner.map(str::to_string),
        policy_id: None,
        policy: None,
        train_seed: seed,
        trained_evader_speed: None,
        m1_run: None,
        stats: [(method, acc.stats())].into_iter().collect(),
    }
}

#[test]
fn tests_over_seeds_pair_a_learner_with_fixed_methods_and_with_learners_of_the_same_seeds() {
    let mut evaluations = vec![evaluation_of(Method::M2, None, None, 50, 100)];
    for (seed, a, b) in [(0, 60, 40), (1, 70, 45), (2, 55, 55)] {
        evaluations.push(evaluation_of(Method::M1, Some("a"), Some(seed), a, 100));
        evaluations.push(evaluation_of(Method::M1, Some("b"), Some(seed), b, 100));
    }
    let tests = super::seeds::seed_tests(&evaluations);
    let names: Vec<(&str, &str, Outcome)> = tests.iter().map(|t| (t.a.as_str(), t.b.as_str(), t.outcome)).collect();
    assert_eq!(names.len(), 6, "{names:?}");
    let a_vs_b = tests.iter().find(|t| t.a == "m1:a" && t.b == "m1:b" && t.outcome == Outcome::Captured).unwrap();
    // Differences 20, 25, 0 per 100 games.
    let c = &a_vs_b.comparison;
    assert_eq!((c.seeds, c.a_higher, c.b_higher, c.ties), (3, 2, 0, 1));
    assert!((c.mean_difference - 0.15).abs() < 1e-12);
    assert_eq!((c.sign_p, c.wilcoxon_p, c.smallest_p), (0.5, 0.5, 0.5));
    assert_eq!(a_vs_b.train_seeds, [0, 1, 2]);
    // A running cell (games differ in number) has none yet.
    evaluations.push(evaluation_of(Method::Seek, None, None, 1, 40));
    assert!(super::seeds::seed_tests(&evaluations).is_empty());
}
