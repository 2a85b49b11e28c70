use super::*;

#[test]
fn the_papers_update_on_a_hand_computed_transition() {
    // w = [1, 0.5, 0.25, 2], zeta = [0.8, 0.4, 0.2, 0.6]: Q = 0.8 + 0.2 + 0.05 + 1.2 = 2.25.
    // Every next pair has zeta' = [0, 0, 0, 1], so every entry of the next matrix and its
    // value V' are w . zeta' = 2. With R = 0.5 and gamma = 0.9: Delta = 0.5 + 1.8 - 2.25 =
    // 0.05, and with alpha = 0.1 the update is w += 0.005 zeta.
    let spec = TrainingSpec::paper().checked().unwrap();
    let mut st = LearnerState::papers([1.0, 0.5, 0.25, 2.0]);
    let mut learner = Learner::resume(&spec, &st).unwrap();
    let transition = Transition { zeta: [0.8, 0.4, 0.2, 0.6], reward: 0.5, next: Some([[0.0, 0.0, 0.0, 1.0]; 8]) };
    let loss =
        learner.update(spec.spec(), &mut st, transition, 0.1, &mut stream(0, 0, Stream::TrainingReplay)).unwrap();
    assert!((loss - 0.5 * 0.05 * 0.05).abs() < 1e-15, "{loss}");
    let expected = [1.004, 0.502, 0.251, 2.003];
    for (a, b) in st.online.iter().zip(expected) {
        assert!((a - b).abs() < 1e-12, "{:?}", st.online);
    }
    assert_eq!(learner.linear_weights().unwrap().to_vec(), st.online);
    // An absorbing next stage has value 0: Delta = 0.5 - Q.
    let q = QWeights(learner.linear_weights().unwrap()).q(&[0.8, 0.4, 0.2, 0.6]);
    let before = st.online.clone();
    learner
        .update(
            spec.spec(),
            &mut st,
            Transition { zeta: [0.8, 0.4, 0.2, 0.6], reward: 0.5, next: None },
            0.1,
            &mut stream(0, 0, Stream::TrainingReplay),
        )
        .unwrap();
    assert!((st.online[0] - (before[0] + 0.1 * (0.5 - q) * 0.8)).abs() < 1e-12);
}

#[test]
fn the_target_network_reads_through_the_scaler_frozen_at_its_copy() {
    let spec = TrainingSpec {
        q: super::super::QFamily::Mlp,
        hidden: Some(vec![8]),
        target_sync: 3,
        input_scaling: InputScaling::Standardize,
        ..TrainingSpec::paper()
    }
    .checked()
    .unwrap();
    let (mut learner, mut st) = Learner::new(&spec, [0.5; 4]).unwrap();
    let zetas: [[f64; 4]; 8] = std::array::from_fn(|k| [0.1 * k as f64, 0.3, 0.7 - 0.05 * k as f64, 0.2]);
    let mut rng = stream(0, 0, Stream::TrainingReplay);
    let mut transition = |learner: &mut Learner, st: &mut LearnerState, shift: f64| {
        let zeta = [shift, 1.0 - shift, 0.5 * shift, 0.9];
        let features = StageFeatures {
            directions: [Vec2::zeros(); 4],
            heading: [zeta[0]; 4],
            next: [[[zeta[1], zeta[2], zeta[3], 0.0]; 4]; 2],
        };
        learner.observe(st, &features);
        learner.update(spec.spec(), st, Transition { zeta, reward: 0.1, next: Some(zetas) }, 0.01, &mut rng).unwrap();
    };
    for k in 0..3 {
        transition(&mut learner, &mut st, 0.2 * f64::from(k));
    }
    // Just copied: the target's scaler is the live one.
    assert_eq!(st.target_scaler, st.scaler);
    let frozen = learner.next_value(&zetas);
    // Between copies the live scaler moves on; the target's value does not.
    transition(&mut learner, &mut st, 0.9);
    assert_ne!(st.target_scaler, st.scaler, "the live scaler moved");
    assert_eq!(learner.next_value(&zetas).to_bits(), frozen.to_bits());
    // And a checkpoint keeps it: the resumed learner values the stage the same.
    let saved: LearnerState = serde_json::from_str(&serde_json::to_string(&st).unwrap()).unwrap();
    let mut resumed = Learner::resume(&spec, &saved).unwrap();
    assert_eq!(resumed.next_value(&zetas).to_bits(), frozen.to_bits());
}

#[test]
fn a_saved_state_must_fit_its_spec() {
    let spec = TrainingSpec { target_sync: 10, ..TrainingSpec::paper() }.checked().unwrap();
    let (_, state) = Learner::new(&spec, [0.5; 4]).unwrap();
    assert!(Learner::resume(&spec, &state).is_ok());
    let without_target = LearnerState { target: None, ..state.clone() };
    assert!(Learner::resume(&spec, &without_target).unwrap_err().message.contains("lacks a target network"));
    let short = LearnerState { online: vec![0.5; 3], ..state };
    assert_eq!(Learner::resume(&spec, &short).unwrap_err().field, "checkpoint");
}

#[test]
fn a_transition_takes_the_bytes_the_docs_state() {
    // README and `--max-replay-mib`'s help: 304 bytes, so a million transitions are 290 MiB.
    assert_eq!(TRANSITION_BYTES, 304);
}
