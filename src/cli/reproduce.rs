//! `pegq reproduce`: the paper's Tables I and II (and, with --readings, under every pursuit
//! law).

use clap::Args;
use pegq::domain::params::LearnerInput;
use pegq::engine::params::{Arena, CaptureCheck, ParamError};
use pegq::jobs::Threads;
use pegq::lab::experiments::{
    paper_tables, reproduce_learners, reproduce_readings, reproduce_table, ReadingsTable, ReproduceSpec,
};
use pegq::lab::report;

use super::{print_json, thread_pool, Failure, Progress};

#[derive(Args)]
pub struct ReproduceArgs {
    /// Evaluation episodes per table.
    #[arg(long, default_value_t = 1000)]
    episodes: u64,
    /// Evaluation seed; training run k uses seed + k.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Independent M-1 training runs per table (M-1 rates are reported as mean and spread).
    #[arg(long, default_value_t = 1)]
    train_seeds: u64,
    /// Episodes per training run.
    #[arg(long, default_value_t = 2000)]
    training_episodes: u64,
    /// Worker threads [all cores; at most 1024].
    #[arg(long)]
    threads: Option<Threads>,
    /// How training and evaluation games detect capture and arrival: continuous or sampled.
    #[arg(long, default_value = "continuous")]
    capture_check: CaptureCheck,
    /// The arena of the evaluation games: open (the unbounded plane, the paper's) or walled
    /// (walls keep every player inside [0, grid]^2); training keeps the paper's open unit
    /// arena.
    #[arg(long, default_value = "open")]
    arena: Arena,
    /// Read both tables under each pursuit law (relay, all_pursue, relay_intercept,
    /// all_intercept), with every method plus seek, the target-dominated share and paired tests
    /// of M-1 against M-2.
    #[arg(long, conflicts_with = "learners")]
    readings: bool,
    /// Play both tables with these learners beside M-2 and M-3: a JSON file holding an object
    /// of named learners (each training options over the paper's, as a study's `learners`),
    /// or a study spec with a `learners` key (docs/studies/learners-table1.json). Every
    /// learner is trained --train-seeds times and compared with the others seed by seed.
    #[arg(long, value_name = "FILE")]
    learners: Option<std::path::PathBuf>,
    /// M-1's learner, as `pegq train` takes it (--q mlp --hidden 32,32 --target-sync 500 ...);
    /// with --learners, learners come from the file instead.
    #[command(flatten)]
    learner: LearnerInput,
    /// Print the results as JSON.
    #[arg(long)]
    json: bool,
    /// No progress bar (it shows only when stderr is a terminal anyway).
    #[arg(long)]
    quiet: bool,
}

/// The flag of a reproduction parameter (the training ones are nested under `train`).
fn reproduce_failure(e: ParamError) -> Failure {
    let flag = match e.field.as_ref() {
        "train.episodes" => "training-episodes".to_string(),
        "train.seeds" | "train_seeds" => "train-seeds".to_string(),
        other if other.starts_with("learners") => {
            return Failure::Usage(format!("--learners: {}: {}", e.field, e.message))
        }
        other => other.trim_start_matches("train.").replace('_', "-"),
    };
    Failure::Usage(format!("--{flag}: {}", e.message))
}

/// The learners of `--learners FILE`: an object of named learners, or a study spec's.
fn read_learners(path: &std::path::Path) -> Result<serde_json::Map<String, serde_json::Value>, Failure> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Failure::Usage(format!("--learners: cannot read {}: {e}", path.display())))?;
    let value: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| Failure::Usage(format!("--learners: {} is not JSON: {e}", path.display())))?;
    let learners = match value.get("learners") {
        Some(inner) => inner.clone(),
        None => value,
    };
    match learners {
        serde_json::Value::Object(map) if !map.is_empty() => Ok(map),
        _ => Err(Failure::Usage(format!(
            "--learners: {} must hold an object of named learners, e.g. {{\"linear\": {{}}, \"mlp\": {{\"q\": \"mlp\"}}}}",
            path.display()
        ))),
    }
}

/// Both tables as studies (`--readings`, `--learners`): JSON, or each rendered by `render`.
fn print_tables(
    tables: Result<Vec<ReadingsTable>, ParamError>,
    progress: &Progress,
    json: bool,
    render: fn(&ReadingsTable) -> String,
) -> Result<(), Failure> {
    let tables = tables.map_err(reproduce_failure)?;
    progress.finish();
    if json {
        return print_json(&tables);
    }
    for t in &tables {
        println!("{}", render(t));
    }
    Ok(())
}

pub fn run(args: ReproduceArgs) -> Result<(), Failure> {
    let spec = ReproduceSpec {
        episodes: args.episodes,
        seed: args.seed,
        train_seeds: args.train_seeds,
        training_episodes: args.training_episodes,
        capture_check: args.capture_check,
        arena: args.arena,
        learner: args.learner,
    };
    let pool = thread_pool(args.threads)?;
    let progress = Progress::new(args.quiet);
    if let Some(path) = &args.learners {
        if !spec.learner.is_unset() {
            return Err(Failure::Usage(
                "--learners: the file names the learners; give no learner flags (--q, --hidden, ...) with it".into(),
            ));
        }
        let learners = read_learners(path)?;
        let tables = pool.install(|| {
            reproduce_learners(&spec, &learners, |name, done, total| progress.set(done, total, name.to_string()))
        });
        return print_tables(tables, &progress, args.json, report::learners_table);
    }
    if args.readings {
        let tables =
            pool.install(|| reproduce_readings(&spec, |name, done, total| progress.set(done, total, name.to_string())));
        return print_tables(tables, &progress, args.json, report::readings_table);
    }
    let mut results = Vec::new();
    for table in paper_tables() {
        progress.set(0, 1, table.name);
        let result = pool.install(|| reproduce_table(&table, &spec)).map_err(reproduce_failure)?;
        if !args.json {
            progress.finish();
            println!("{}", report::reproduced_table(&result, &spec));
        }
        results.push(result);
    }
    progress.finish();
    if args.json {
        print_json(&results)?;
    }
    Ok(())
}
