//! The parameters of training and evaluation jobs: defaults, checks and their JSON.

use super::*;

#[test]
fn empty_training_params_are_the_papers() {
    let p = TrainInput::default().resolve(u64::MAX).unwrap();
    assert_eq!(p.game.pursuers, 3);
    assert_eq!(p.episodes, 2000);
    assert_eq!(p.max_episodes(), 4000);
    assert_eq!((p.gamma, p.alpha, p.alpha_decay, p.beta, p.beta_final), (0.9, 0.1, 0.9, 0.9, 0.01));
    assert!(p.game.max_time.is_some());
    // The flat JSON round-trips and names fields like the CLI flags.
    let json = serde_json::to_value(&p).unwrap();
    assert_eq!(json["evader_speed"], 1.0);
    assert_eq!(serde_json::from_value::<TrainParams>(json).unwrap(), p);
}

#[test]
fn evaluation_params_resolve_and_check() {
    let p = EvaluateInput::default().resolve(None, u64::MAX).unwrap();
    assert_eq!(p.methods, vec![Method::M2, Method::M3]);
    assert_eq!((p.game.pursuers, p.game.evader_speed, p.game.grid, p.episodes), (5, 0.9, 10.0, 1000));
    let m1 = EvaluateInput { methods: Some(vec![Method::M1]), ..Default::default() };
    assert_eq!(m1.resolve(None, u64::MAX).unwrap_err().field, "weights_id");
    let capped = EvaluateInput { episodes: Some(11), ..Default::default() };
    assert_eq!(capped.resolve(None, 10).unwrap_err().field, "episodes");
    let zero = EvaluateInput { game: GameInput { pursuers: Some(0), ..Default::default() }, ..Default::default() };
    assert_eq!(zero.resolve(None, u64::MAX).unwrap_err().field, "pursuers");
    let stray = EvaluateInput { weights_id: Some(WeightsId(1)), ..Default::default() };
    assert_eq!(stray.resolve(None, u64::MAX).unwrap_err().field, "weights_id");
}

/// Game fields a resolved spec leaves out at their default: per-pursuer speeds (one speed for
/// all), and the open arena (so specs stored before walls existed read back the same).
const UNSTORED_WHEN_DEFAULT: [&str; 2] = ["pursuer_speeds", "arena"];

#[test]
fn resolved_params_are_stored_flat_with_every_field() {
    let key_set = |v: &Value| v.as_object().unwrap().keys().cloned().collect::<std::collections::BTreeSet<_>>();
    let train = serde_json::to_value(TrainInput::default().resolve(u64::MAX).unwrap()).unwrap();
    let expected: std::collections::BTreeSet<String> = GAME_FIELDS
        .iter()
        .chain(TRAIN_FIELDS.iter())
        .filter(|f| !UNSTORED_WHEN_DEFAULT.contains(f) && !LEARNER_FIELDS.contains(f))
        .map(|f| f.to_string())
        .collect();
    assert_eq!(key_set(&train), expected);
    // A network's run names every learner field but those it leaves unset.
    let learner = LearnerInput {
        q: Some(QFamily::Mlp),
        optimizer: Some(Optimizer::Adam),
        target_sync: Some(100),
        replay: Some(Replay { capacity: 1000, batch: 8 }),
        loss: Some(Loss::Huber),
        reward_clip: Some(1.0),
        input_scaling: Some(InputScaling::Standardize),
        pursuers_in_env: Some(true),
        ..Default::default()
    };
    let mlp = TrainInput { learner, ..Default::default() };
    let resolved = mlp.resolve(u64::MAX).unwrap();
    let json = serde_json::to_value(&resolved).unwrap();
    for field in LEARNER_FIELDS.iter() {
        assert!(json.get(field).is_some(), "{field} missing from {json}");
    }
    assert_eq!(json["hidden"], serde_json::json!([32, 32]));
    assert_eq!(json["replay"], serde_json::json!({"capacity": 1000, "batch": 8}));
    assert_eq!(serde_json::from_value::<TrainParams>(json).unwrap(), resolved);
    let evaluation = serde_json::to_value(EvaluateInput::default().resolve(None, u64::MAX).unwrap()).unwrap();
    let expected: std::collections::BTreeSet<String> = GAME_FIELDS
        .iter()
        .chain(["methods", "weights_id", "episodes", "seed", "pursuit"].iter())
        .filter(|f| !UNSTORED_WHEN_DEFAULT.contains(f))
        .map(|f| f.to_string())
        .collect();
    assert_eq!(key_set(&evaluation), expected);
    assert_eq!(evaluation["weights_id"], Value::Null);
    let back: EvaluateParams = serde_json::from_value(evaluation).unwrap();
    assert_eq!(back, EvaluateInput::default().resolve(None, u64::MAX).unwrap());
    // A stored training without max_episodes is not a resolved one.
    let mut partial = train.clone();
    partial.as_object_mut().unwrap().remove("max_episodes");
    assert!(serde_json::from_value::<TrainParams>(partial).unwrap_err().to_string().contains("max_episodes"));
}

#[test]
fn field_lists_are_the_structs_fields() {
    assert_eq!(GAME_FIELDS.len(), 11);
    // The game input takes exactly the fields of the game spec it fills.
    assert_eq!(*GAME_FIELDS, serde_fields::<GameSpec>());
    assert!(TRAIN_FIELDS.contains(&"alpha_decay") && !TRAIN_FIELDS.contains(&"game"));
    assert!(LEARNER_FIELDS.iter().all(|f| TRAIN_FIELDS.contains(f)) && !TRAIN_FIELDS.contains(&"learner"));
    assert_eq!(LEARNER_FIELDS.len(), 10);
    assert!(EVALUATE_FIELDS.contains(&"initial_conditions") && !EVALUATE_FIELDS.contains(&"game"));
    // A training job's resolved params name every input field, game fields flat.
    let resolved = serde_json::to_value(TrainInput::default().resolve(u64::MAX).unwrap()).unwrap();
    for field in GAME_FIELDS
        .iter()
        .chain(TRAIN_FIELDS.iter())
        .filter(|f| !UNSTORED_WHEN_DEFAULT.contains(f) && !LEARNER_FIELDS.contains(f))
    {
        assert!(resolved.get(field).is_some(), "{field} missing from {resolved}");
    }
}
