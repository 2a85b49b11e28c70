//! A database written by pegq's first schema opens under the current one with every row kept.

use pegq::domain::{EvaluationId, JobId, JobKind, JobSpec, JobStatus, WeightsId};
use pegq::store::Store;

#[tokio::test(flavor = "multi_thread")]
async fn a_version_one_database_is_migrated_in_place() {
    let dir = tempfile::tempdir().unwrap();
    // The first two migrations alone, as the first release applied them.
    let old = dir.path().join("migrations");
    std::fs::create_dir(&old).unwrap();
    for name in ["0001_init.sql", "0002_decision_time.sql"] {
        std::fs::copy(format!("{}/migrations/sqlite/{name}", env!("CARGO_MANIFEST_DIR")), old.join(name)).unwrap();
    }
    let url = format!("sqlite://{}", dir.path().join("pegq.db").display());
    {
        let options =
            url.parse::<sqlx::sqlite::SqliteConnectOptions>().unwrap().create_if_missing(true).foreign_keys(true);
        let pool = sqlx::SqlitePool::connect_with(options).await.unwrap();
        sqlx::migrate::Migrator::new(old.as_path()).await.unwrap().run(&pool).await.unwrap();
        let train = r#"{"pursuers":3,"pursuer_speed":1.0,"evader_speed":1.0,"grid":1.0,"dt":0.01,"capture_radius":0.01,
            "target_radius":0.01,"max_time":2.8284271247461903,"episodes":10,"max_episodes":20,"seed":1,"gamma":0.9,
            "alpha":0.1,"alpha_decay":0.9,"beta":0.9,"beta_final":0.01,"tol":1e-6}"#;
        let evaluate = r#"{"methods":["m1"],"weights_id":1,"weights":[1.0,2.0,3.0,4.0],"pursuers":5,"pursuer_speed":1.0,
            "evader_speed":0.9,"grid":10.0,"dt":0.01,"capture_radius":0.01,"target_radius":0.01,
            "max_time":31.42696805273545,"episodes":2,"seed":0,"pursuit":"relay"}"#;
        for statement in [
            format!("INSERT INTO jobs (kind, status, params, progress_done, progress_total, created_at) VALUES ('train', 'succeeded', '{train}', 10, 10, 'x')"),
            format!("INSERT INTO jobs (kind, status, params, progress_total, created_at) VALUES ('evaluate', 'running', '{evaluate}', 2, 'y')"),
            "INSERT INTO weights (job_id, w, params, converged, episodes, last_delta_w, summary, created_at) VALUES (1, '[1.0,2.0,3.0,4.0]', '{}', 1, 10, 0.0, '{}', 'x')".into(),
            "INSERT INTO training_log VALUES (1, 0, 'captured', 3, 0.5, 0.1)".into(),
            format!("INSERT INTO evaluations (job_id, params, methods, pursuers, evader_speed, weights_id, created_at) VALUES (2, '{evaluate}', '[\"m1\"]', 5, 0.9, 1, 'y')"),
            "INSERT INTO episodes (evaluation_id, idx, method, outcome, stages, final_time, decision_ns) VALUES (1, 0, 'm1', 'captured', 4, 0.04, 7)".into(),
        ] {
            sqlx::query(&statement).execute(&pool).await.unwrap();
        }
        pool.close().await;
    }

    let store = Store::open(&url, None).await.unwrap();
    let train = store.job(JobId(1)).await.unwrap().unwrap();
    assert_eq!((train.kind(), train.status), (JobKind::Train, JobStatus::Succeeded));
    assert!(matches!(&train.spec, JobSpec::Train(p) if p.seed == 1 && p.episodes == 10));
    assert_eq!(train.weights_id, Some(WeightsId(1)));
    let evaluate = store.job(JobId(2)).await.unwrap().unwrap();
    assert_eq!(evaluate.evaluation_id, Some(EvaluationId(1)));
    let weights = store.weights(WeightsId(1)).await.unwrap().unwrap();
    assert_eq!(weights.w, [1.0, 2.0, 3.0, 4.0]);
    assert_eq!(store.training_log(JobId(1), 0, 0, 10).await.unwrap().len(), 1);
    let evaluation = store.evaluation(EvaluationId(1)).await.unwrap().unwrap();
    assert_eq!(evaluation.params.game.pursuers, 5);
    let episodes = store.episodes_in_range(EvaluationId(1), 0, 10).await.unwrap();
    assert_eq!((episodes.len(), episodes[0].decision_ns), (1, 7));
    // New rows continue the old ids.
    let spec = JobSpec::Train(pegq::domain::params::TrainInput::default().resolve(u64::MAX).unwrap());
    assert_eq!(store.insert_job(&spec).await.unwrap().id, JobId(3));
}
