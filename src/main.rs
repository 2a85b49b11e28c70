//! The `pegq` command line: parses arguments and calls the library.

use std::io::{IsTerminal, Write};
use std::ops::ControlFlow;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};
use pegq::domain::params::{EvaluateInput, GameInput, TrainInput};
use pegq::domain::study::StudyInput;
use pegq::engine::episode::InitialConditions;
use pegq::engine::evaluation::Evaluator;
use pegq::engine::params::{CaptureCheck, ParamError};
use pegq::engine::policy::Method;
use pegq::engine::pursuit::PursuitPolicy;
use pegq::engine::solver::{solve, PayoffMatrix};
use pegq::engine::training::{train, TrainingSpec, TrainingSummary};
use pegq::experiments::{paper_tables, reproduce_table, ReproduceSpec, Scenario};
use pegq::files::{read_initial_conditions, read_weights, write_json, FileError};
use pegq::report;

#[derive(Parser)]
#[command(name = "pegq", version, about = "Multi-player pursuit-evasion games solved as zero-sum matrix games")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the HTTP experiment server.
    Serve(ServeArgs),
    /// Run jobs from a shared database (PostgreSQL) until stopped; SIGTERM checkpoints the
    /// running jobs and releases them to other workers.
    Worker(WorkerArgs),
    /// Evaluate evader methods on the same random games and print their outcome rates.
    Eval(EvalArgs),
    /// Learn M-1's weights by min-max Q-learning (Algorithm 2).
    Train(TrainArgs),
    /// Train M-1 and evaluate M-1, M-2 and M-3 in the settings of the paper's Tables I and II.
    Reproduce(ReproduceArgs),
    /// Measure the per-stage decision cost of M-1, M-2 and M-3 for 1 to 50 pursuers, and
    /// whole-episode throughput.
    Bench(BenchArgs),
    /// Run a study (a grid of settings, M-1 over training seeds, paired tests) from a JSON spec,
    /// the same `params` that `POST /v1/jobs {"kind":"study"}` takes.
    Study(StudyArgs),
    /// Solve a zero-sum matrix game (rows minimize, columns maximize) and print JSON.
    SolveGame {
        /// The payoff matrix as JSON rows, e.g. '[[3,1],[0,2]]'.
        #[arg(long)]
        matrix: String,
    },
}

/// Flags of the physical game. Unset flags take the command's defaults (the paper's values).
#[derive(Args, Clone, Default)]
struct GameArgs {
    /// Number of pursuers N [eval: 5, train: 3].
    #[arg(long)]
    pursuers: Option<usize>,
    /// Speed of every pursuer [1].
    #[arg(long, allow_negative_numbers = true)]
    pursuer_speed: Option<f64>,
    /// Per-pursuer speeds (comma separated), overriding --pursuer-speed.
    #[arg(long, allow_negative_numbers = true, value_delimiter = ',')]
    pursuer_speeds: Option<Vec<f64>>,
    /// Evader speed [eval: 0.9, train: 1].
    #[arg(long, allow_negative_numbers = true)]
    evader_speed: Option<f64>,
    /// Side of the square arena in which initial conditions are drawn [eval: 10, train: 1].
    #[arg(long, allow_negative_numbers = true)]
    grid: Option<f64>,
    /// Sampling period, in game time units (distance over speed) [0.01].
    #[arg(long, allow_negative_numbers = true)]
    dt: Option<f64>,
    /// Capture radius ell [0.01].
    #[arg(long, allow_negative_numbers = true)]
    capture_radius: Option<f64>,
    /// Target radius epsilon [0.01].
    #[arg(long, allow_negative_numbers = true)]
    target_radius: Option<f64>,
    /// Time bound T_f, in game time units [twice the evader's time to cross the arena
    /// diagonal].
    #[arg(long, allow_negative_numbers = true)]
    max_time: Option<f64>,
    /// When capture and arrival are detected: continuous (anywhere along each step) or
    /// sampled (at the stages k dt only, the paper's letter) [continuous].
    #[arg(long)]
    capture_check: Option<CaptureCheck>,
}

impl GameArgs {
    fn input(&self) -> GameInput {
        GameInput {
            pursuers: self.pursuers,
            pursuer_speed: self.pursuer_speed,
            pursuer_speeds: self.pursuer_speeds.clone(),
            evader_speed: self.evader_speed,
            grid: self.grid,
            dt: self.dt,
            capture_radius: self.capture_radius,
            target_radius: self.target_radius,
            max_time: self.max_time,
            capture_check: self.capture_check,
        }
    }
}

#[derive(Args)]
struct EvalArgs {
    /// Methods to compare, comma separated (m1, m2, m3, seek).
    #[arg(long, value_delimiter = ',', default_value = "m2,m3")]
    methods: Vec<Method>,
    #[command(flatten)]
    game: GameArgs,
    /// Episodes [1000; 1 with --scenario or --initial-conditions].
    #[arg(long)]
    episodes: Option<u64>,
    /// Episode i's initial conditions depend on (seed, i) only.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The pursuers' strategy: relay (the paper's), all_pursue, relay_intercept or
    /// all_intercept.
    #[arg(long, default_value = "relay")]
    pursuit: PursuitPolicy,
    /// M-1's weights: a file written by `pegq train --out`.
    #[arg(long)]
    weights: Option<PathBuf>,
    /// Play every episode from a named configuration of the paper (fig3).
    #[arg(long, conflicts_with = "initial_conditions")]
    scenario: Option<Scenario>,
    /// Play every episode from the positions in this JSON file
    /// ({"evader":[x,y],"pursuers":[[x,y],...],"target":[x,y]}).
    #[arg(long)]
    initial_conditions: Option<PathBuf>,
    /// Write the trajectory of episode --trajectory-episode of every method to this JSON file.
    #[arg(long)]
    trajectory: Option<PathBuf>,
    /// Which episode --trajectory records [0].
    #[arg(long, default_value_t = 0, requires = "trajectory")]
    trajectory_episode: u64,
    /// Draw the recorded game of every method side by side to this SVG file.
    #[arg(long, requires = "trajectory")]
    svg: Option<PathBuf>,
    /// Worker threads [all cores].
    #[arg(long)]
    threads: Option<usize>,
    /// Print the statistics as JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// No progress bar (it shows only when stderr is a terminal anyway).
    #[arg(long)]
    quiet: bool,
}

#[derive(Args)]
struct TrainArgs {
    #[command(flatten)]
    game: GameArgs,
    /// Training episodes N_tr [2000].
    #[arg(long)]
    episodes: Option<u64>,
    /// Hard cap on episodes while |delta w| > tol [twice --episodes].
    #[arg(long)]
    max_episodes: Option<u64>,
    /// Seed of the initial weights, the training games and the action samples [0].
    #[arg(long)]
    seed: Option<u64>,
    /// Discount factor [0.9].
    #[arg(long, allow_negative_numbers = true)]
    gamma: Option<f64>,
    /// Initial learning rate [0.1].
    #[arg(long, allow_negative_numbers = true)]
    alpha: Option<f64>,
    /// Learning-rate decay per episode [0.9].
    #[arg(long, allow_negative_numbers = true)]
    alpha_decay: Option<f64>,
    /// Initial exploration probability [0.9].
    #[arg(long, allow_negative_numbers = true)]
    beta: Option<f64>,
    /// Final exploration probability, reached linearly after --episodes [0.01].
    #[arg(long, allow_negative_numbers = true)]
    beta_final: Option<f64>,
    /// Convergence tolerance on |delta w| per episode [1e-6].
    #[arg(long, allow_negative_numbers = true)]
    tol: Option<f64>,
    /// Write the weights, parameters and per-episode log to this JSON file.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
    /// No progress bar (it shows only when stderr is a terminal anyway).
    #[arg(long)]
    quiet: bool,
}

#[derive(Args)]
struct BenchArgs {
    /// Decisions timed per method and number of pursuers.
    #[arg(long, default_value_t = 2000)]
    decisions: usize,
    /// Episodes per throughput measurement.
    #[arg(long, default_value_t = 200)]
    episodes: u64,
    /// Numbers of pursuers (comma separated).
    #[arg(long, value_delimiter = ',', default_value = "1,2,3,5,10,20,50")]
    pursuers: Vec<usize>,
    /// M-1's weights [trained with the paper's defaults, seed 0].
    #[arg(long)]
    weights: Option<PathBuf>,
    /// Print the results as JSON.
    #[arg(long)]
    json: bool,
    /// Draw the per-stage cost against N for every method (log scale) to this SVG file.
    #[arg(long)]
    svg: Option<PathBuf>,
}

#[derive(Args)]
struct ServeArgs {
    /// Address to listen on, HOST:PORT (a name such as localhost is resolved; port 0 picks a
    /// free port).
    #[arg(long, default_value = "127.0.0.1:8080")]
    addr: String,
    /// The database: sqlite://PATH (or a path), created if missing, or
    /// postgres://USER@HOST[:PORT]/DB, shared with `pegq worker` processes.
    #[arg(long, env = "DATABASE_URL", default_value = "sqlite://pegq.db")]
    database: String,
    /// Serve the API without running jobs (`pegq worker` processes run them).
    #[arg(long)]
    api_only: bool,
    /// The name this server lists under in GET /v1/workers [HOST-PID].
    #[arg(long)]
    name: Option<String>,
    /// Seconds a running job stays this process's without a heartbeat; after a crash its jobs
    /// resume (here or in another worker) once their lease has expired.
    #[arg(long, default_value_t = 10.0)]
    lease_seconds: f64,
    /// Episodes per unit (shard) of the evaluations and study cells submitted here, which idle
    /// workers compute ahead of a job's holder: a multiple of 8192. Raise it for many workers
    /// (docs/scaling.md).
    #[arg(long, default_value = "8192")]
    unit_episodes: pegq::store::UnitEpisodes,
    /// Threads of the simulation pool [all cores; at most 1024].
    #[arg(long)]
    workers: Option<usize>,
    /// Nice value (0 to 19) of the simulation threads, so the API stays responsive while they
    /// keep every core busy; 0 runs them at the server's priority.
    #[arg(long, default_value_t = 10)]
    worker_nice: i32,
    /// Jobs running at once; the others wait in the queue in order.
    #[arg(long, default_value_t = 2)]
    max_concurrent_jobs: usize,
    /// Jobs that may wait in the queue; a submission beyond gets 429 with Retry-After.
    #[arg(long, default_value_t = 10_000)]
    max_queued_jobs: u64,
    /// Most episodes one evaluation (or training, as max_episodes) may request.
    #[arg(long, default_value_t = 10_000_000)]
    max_episodes: u64,
    /// Most games one job may play in all (episodes x methods over every cell and M-1 run of
    /// a study, plus training episodes); a larger job gets 422.
    #[arg(long, default_value_t = pegq::domain::DEFAULT_MAX_JOB_WORK, value_parser = clap::value_parser!(u64).range(1..))]
    max_job_work: u64,
    /// Largest size, in MiB, the database may grow to; a job that would grow it further fails
    /// with a clear error, and the server and every earlier result stay [no limit].
    #[arg(long)]
    max_database_mib: Option<u64>,
    /// Event streams (/v1/events, /v1/jobs/{id}/events) open at once; beyond, 503.
    #[arg(long, default_value_t = pegq::server::DEFAULT_MAX_STREAMS, value_parser = max_streams)]
    max_streams: usize,
}

fn max_streams(text: &str) -> Result<usize, String> {
    match text.trim().parse::<usize>() {
        Ok(n) if (1..=1_000_000).contains(&n) => Ok(n),
        _ => Err(format!("must be a whole number from 1 to 1000000, got '{text}'")),
    }
}

#[derive(Args)]
struct WorkerArgs {
    /// The shared database, postgres://USER@HOST[:PORT]/DB (a sqlite:// file works for workers
    /// on one machine).
    #[arg(long, env = "DATABASE_URL")]
    database: String,
    /// Simulation threads [all cores; at most 1024].
    #[arg(long)]
    threads: Option<usize>,
    /// The name this worker lists under in GET /v1/workers [HOST-PID].
    #[arg(long)]
    name: Option<String>,
    /// Jobs this worker runs at once.
    #[arg(long, default_value_t = 1)]
    max_concurrent_jobs: usize,
    /// Seconds a running job stays this worker's without a heartbeat.
    #[arg(long, default_value_t = 10.0)]
    lease_seconds: f64,
    /// Nice value (0 to 19) of the simulation threads.
    #[arg(long, default_value_t = 10)]
    worker_nice: i32,
}

#[derive(Args)]
struct StudyArgs {
    /// The study as JSON, e.g. {"vary":{"pursuers":[4,5]},"train":{"seeds":3},"episodes":1000}.
    #[arg(long)]
    spec: PathBuf,
    /// Print the results as JSON.
    #[arg(long)]
    json: bool,
    /// Also write one CSV row per cell and method (and training seed for M-1) to this file.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Worker threads [all cores].
    #[arg(long)]
    threads: Option<usize>,
    /// No progress bar (it shows only when stderr is a terminal anyway).
    #[arg(long)]
    quiet: bool,
}

#[derive(Args)]
struct ReproduceArgs {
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
    /// Worker threads [all cores].
    #[arg(long)]
    threads: Option<usize>,
    /// How training and evaluation games detect capture and arrival: continuous or sampled.
    #[arg(long, default_value = "continuous")]
    capture_check: CaptureCheck,
    /// Read both tables under each pursuit law (relay, all_pursue, relay_intercept,
    /// all_intercept), with every method plus seek, the target-dominated share and paired tests
    /// of M-1 against M-2.
    #[arg(long)]
    readings: bool,
    /// Print the results as JSON.
    #[arg(long)]
    json: bool,
    /// No progress bar (it shows only when stderr is a terminal anyway).
    #[arg(long)]
    quiet: bool,
}

/// A failure, reported as `error: ...` with exit code 2 for bad input and 1 otherwise.
enum Failure {
    Usage(String),
    Runtime(String),
}

impl From<ParamError> for Failure {
    fn from(e: ParamError) -> Self {
        Failure::Usage(format!("--{}: {}", e.field.replace('_', "-"), e.message))
    }
}

impl From<FileError> for Failure {
    fn from(e: FileError) -> Self {
        match e {
            FileError::Write { .. } => Failure::Runtime(e.to_string()),
            _ => Failure::Usage(e.to_string()),
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Serve(args) => serve(args),
        Command::Worker(args) => worker(args),
        Command::Eval(args) => eval(args),
        Command::Train(args) => train_command(args),
        Command::Reproduce(args) => reproduce(args),
        Command::Bench(args) => bench(args),
        Command::Study(args) => study(args),
        Command::SolveGame { matrix } => solve_game(&matrix),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Usage(message)) => {
            eprintln!("error: {message}");
            ExitCode::from(2)
        }
        Err(Failure::Runtime(message)) => {
            eprintln!("error: {message}");
            ExitCode::from(1)
        }
    }
}

/// Most threads a pool may have (far beyond any machine this runs on; a typo must not hang
/// start-up spawning a hundred thousand threads).
const MAX_THREADS: usize = 1024;

/// A token from the environment: unset is `None`; set but empty is refused, never read as
/// "no token" (that would run the server open by accident).
fn token(name: &str) -> Result<Option<String>, Failure> {
    match std::env::var(name) {
        Err(_) => Ok(None),
        Ok(t) if t.trim().is_empty() => {
            Err(Failure::Usage(format!("{name} is set but empty; unset it to run without a token")))
        }
        Ok(t) => Ok(Some(t)),
    }
}

/// Logs on stderr (info unless RUST_LOG says otherwise), coloured only on a terminal.
fn init_logging() {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .init();
}

fn serve(args: ServeArgs) -> Result<(), Failure> {
    init_logging();
    match args.workers {
        Some(n) if n == 0 || n > MAX_THREADS => {
            return Err(Failure::Usage(format!("--workers: must be between 1 and {MAX_THREADS}, got {n}")))
        }
        _ => {}
    }
    if args.max_concurrent_jobs == 0 || args.max_concurrent_jobs > MAX_THREADS {
        return Err(Failure::Usage(format!("--max-concurrent-jobs: must be between 1 and {MAX_THREADS}")));
    }
    if args.max_episodes == 0 {
        return Err(Failure::Usage("--max-episodes: must be at least 1".into()));
    }
    if !(0..=19).contains(&args.worker_nice) {
        return Err(Failure::Usage(format!("--worker-nice: must be between 0 and 19, got {}", args.worker_nice)));
    }
    if args.max_database_mib == Some(0) {
        return Err(Failure::Usage("--max-database-mib: must be at least 1".into()));
    }
    if args.max_queued_jobs == 0 {
        return Err(Failure::Usage("--max-queued-jobs: must be at least 1".into()));
    }
    lease_seconds(args.lease_seconds)?;
    let database_url =
        pegq::server::database_url(&args.database).map_err(|e| Failure::Usage(format!("--database: {e}")))?;
    let api_token = token("PEGQ_API_TOKEN")?;
    let read_token = token("PEGQ_READ_TOKEN")?;
    if read_token.is_some() && api_token.is_none() {
        return Err(Failure::Usage(
            "PEGQ_READ_TOKEN is set without PEGQ_API_TOKEN: writes would be open while reads are not".into(),
        ));
    }
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| Failure::Runtime(format!("cannot start the async runtime: {e}")))?;
    runtime.block_on(async {
        let addr = tokio::net::lookup_host(&args.addr)
            .await
            .ok()
            .and_then(|mut addrs| addrs.next())
            .ok_or_else(|| Failure::Usage(format!("--addr: '{}' is not HOST:PORT of this machine", args.addr)))?;
        let config = pegq::server::ServerConfig {
            addr,
            database_url,
            api_only: args.api_only,
            worker_name: args.name,
            lease_seconds: args.lease_seconds,
            unit_episodes: args.unit_episodes,
            workers: args.workers.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())),
            worker_nice: args.worker_nice,
            max_concurrent_jobs: args.max_concurrent_jobs,
            max_queued_jobs: args.max_queued_jobs,
            max_episodes: args.max_episodes,
            max_job_work: args.max_job_work,
            max_database_bytes: args.max_database_mib.map(|m| m.saturating_mul(1 << 20)),
            api_token,
            read_token,
            max_streams: args.max_streams,
        };
        let server = pegq::server::Server::start(&config).await.map_err(|e| Failure::Runtime(e.to_string()))?;
        println!("pegq listening on http://{}", server.addr);
        let _ = std::io::stdout().flush();
        server.run(pegq::server::shutdown_signal()).await.map_err(|e| Failure::Runtime(e.to_string()))
    })
}

/// Leases between 0.1 s and a day: shorter would expire between heartbeats of a busy process.
fn lease_seconds(seconds: f64) -> Result<(), Failure> {
    if !(0.1..=86_400.0).contains(&seconds) {
        return Err(Failure::Usage(format!("--lease-seconds: must be between 0.1 and 86400, got {seconds}")));
    }
    Ok(())
}

fn worker(args: WorkerArgs) -> Result<(), Failure> {
    init_logging();
    match args.threads {
        Some(n) if n == 0 || n > MAX_THREADS => {
            return Err(Failure::Usage(format!("--threads: must be between 1 and {MAX_THREADS}, got {n}")))
        }
        _ => {}
    }
    if args.max_concurrent_jobs == 0 || args.max_concurrent_jobs > MAX_THREADS {
        return Err(Failure::Usage(format!("--max-concurrent-jobs: must be between 1 and {MAX_THREADS}")));
    }
    if !(0..=19).contains(&args.worker_nice) {
        return Err(Failure::Usage(format!("--worker-nice: must be between 0 and 19, got {}", args.worker_nice)));
    }
    lease_seconds(args.lease_seconds)?;
    let database_url =
        pegq::server::database_url(&args.database).map_err(|e| Failure::Usage(format!("--database: {e}")))?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| Failure::Runtime(format!("cannot start the async runtime: {e}")))?;
    runtime.block_on(async {
        let store = pegq::store::Store::open(&database_url, None)
            .await
            .map_err(|e| Failure::Runtime(format!("cannot open the database {database_url}: {e}")))?;
        let config = pegq::jobs::RunnerConfig {
            runs_jobs: true,
            worker_name: args.name,
            lease_seconds: args.lease_seconds,
            workers: args.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())),
            worker_nice: args.worker_nice,
            max_concurrent_jobs: args.max_concurrent_jobs,
            // Submissions go through the API, which checks them; a worker only runs jobs.
            max_queued_jobs: u64::MAX,
            max_episodes: u64::MAX,
            max_job_work: u64::MAX,
        };
        pegq::jobs::run_worker(store, config, pegq::server::shutdown_signal())
            .await
            .map_err(|e| Failure::Runtime(e.to_string()))
    })
}

fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool, Failure> {
    match threads {
        Some(n) if n == 0 || n > MAX_THREADS => {
            return Err(Failure::Usage(format!("--threads: must be between 1 and {MAX_THREADS}, got {n}")))
        }
        _ => {}
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .map_err(|e| Failure::Runtime(format!("cannot start the worker pool: {e}")))
}

/// Whether two paths name the same existing file (through links and relative parts).
fn same_file(a: &std::path::Path, b: &std::path::Path) -> bool {
    match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}

/// Refuse an output path before spending a run on it: it must be creatable and writable.
/// (The file is created empty now and written when the run ends.)
fn writable(path: &std::path::Path, flag: &str) -> Result<(), Failure> {
    if path.is_dir() {
        return Err(Failure::Usage(format!("{flag}: {} is a directory", path.display())));
    }
    std::fs::OpenOptions::new()
        .append(true)
        .create(true)
        .open(path)
        .map(drop)
        .map_err(|e| Failure::Usage(format!("{flag}: cannot write {}: {e}", path.display())))
}

/// The flag of a reproduction parameter (the training ones are nested under `train`).
fn reproduce_failure(e: ParamError) -> Failure {
    let flag = match e.field.as_ref() {
        "train.episodes" => "training-episodes".to_string(),
        "train.seeds" | "train_seeds" => "train-seeds".to_string(),
        other => other.trim_start_matches("train.").replace('_', "-"),
    };
    Failure::Usage(format!("--{flag}: {}", e.message))
}

fn print_json(value: &impl serde::Serialize) -> Result<(), Failure> {
    println!("{}", serde_json::to_string_pretty(value).map_err(|e| Failure::Runtime(e.to_string()))?);
    Ok(())
}

/// A progress bar on stderr when it is a terminal (episodes done, rate, time left); nothing
/// otherwise or with `--quiet`.
struct Progress {
    bar: indicatif::ProgressBar,
    started: std::time::Instant,
}

impl Progress {
    fn new(quiet: bool) -> Self {
        let bar = if quiet || !std::io::stderr().is_terminal() {
            indicatif::ProgressBar::hidden()
        } else {
            indicatif::ProgressBar::with_draw_target(Some(0), indicatif::ProgressDrawTarget::stderr())
        };
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{prefix} [{bar:30}] {human_pos}/{human_len} episodes, {msg}, {eta} left",
            )
            .expect("a valid template")
            .progress_chars("=> "),
        );
        Self { bar, started: std::time::Instant::now() }
    }

    fn set(&self, done: u64, total: u64, label: impl Into<std::borrow::Cow<'static, str>>) {
        let rate = done as f64 / self.started.elapsed().as_secs_f64().max(1e-3);
        self.bar.set_length(total);
        self.bar.set_position(done);
        self.bar.set_prefix(label);
        self.bar.set_message(format!("{rate:.0}/s"));
    }

    fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

fn eval(args: EvalArgs) -> Result<(), Failure> {
    let initial_conditions: Option<InitialConditions> = match (&args.scenario, &args.initial_conditions) {
        (Some(scenario), _) => Some(scenario.initial_conditions()),
        (None, Some(path)) => Some(read_initial_conditions(path)?),
        (None, None) => None,
    };
    if let (Some(init), Some(n)) = (&initial_conditions, args.game.pursuers) {
        if n != init.pursuers.len() {
            return Err(Failure::Usage(format!(
                "--pursuers: {n} given but the initial conditions place {} pursuers",
                init.pursuers.len()
            )));
        }
    }
    let weights = args.weights.as_deref().map(read_weights).transpose()?;
    let input = EvaluateInput {
        methods: Some(args.methods.clone()),
        weights_id: None,
        game: args.game.input(),
        episodes: args.episodes,
        seed: Some(args.seed),
        pursuit: Some(args.pursuit),
        initial_conditions,
    };
    let params = input.resolve(weights, u64::MAX).map_err(|e| match e.field.as_ref() {
        "weights_id" => Failure::Usage("--weights: required when --methods include m1".into()),
        _ => Failure::from(e),
    })?;
    let spec = params.to_spec();
    let evaluator = Evaluator::new(&spec)?;
    for (path, flag) in [(&args.trajectory, "--trajectory"), (&args.svg, "--svg")] {
        if let Some(path) = path {
            writable(path, flag)?;
        }
    }
    if args.trajectory.is_some() && args.trajectory_episode >= evaluator.episodes() {
        return Err(Failure::Usage(format!(
            "--trajectory-episode: {} is not among the {} episodes",
            args.trajectory_episode,
            evaluator.episodes()
        )));
    }
    let pool = thread_pool(args.threads)?;
    let progress = Progress::new(args.quiet);
    let per_episode = evaluator.methods().len() as u64;
    let mut done = 0u64;
    progress.set(0, evaluator.episodes(), "eval");
    let report = pool.install(|| {
        evaluator.run(|batch| {
            done += batch.len() as u64 / per_episode;
            progress.set(done, evaluator.episodes(), "eval");
            ControlFlow::Continue(())
        })
    });
    progress.finish();
    if let Some(path) = &args.trajectory {
        let trajectories: std::collections::BTreeMap<Method, _> =
            evaluator.methods().iter().map(|&m| (m, evaluator.play(m, args.trajectory_episode, true))).collect();
        write_json(path, &trajectories)?;
        if let Some(svg) = &args.svg {
            let panels: Vec<pegq::charts::TrajectoryPanel<'_>> = trajectories
                .iter()
                .map(|(method, episode)| pegq::charts::TrajectoryPanel::of_play(&evaluator, *method, episode))
                .collect();
            let picture = pegq::charts::trajectories_svg(&panels).map_err(|e| Failure::Runtime(e.to_string()))?;
            std::fs::write(svg, picture)
                .map_err(|e| Failure::Runtime(format!("cannot write {}: {e}", svg.display())))?;
        }
    }
    if args.json {
        // The statistics with the setting they come from (every default resolved).
        let mut json = serde_json::to_value(&report).map_err(|e| Failure::Runtime(e.to_string()))?;
        json["params"] = serde_json::to_value(&params).map_err(|e| Failure::Runtime(e.to_string()))?;
        print_json(&json)
    } else {
        print!(
            "{}",
            report::evaluation_table(evaluator.game(), evaluator.episodes(), spec.seed, spec.pursuit, &report)
        );
        Ok(())
    }
}

fn train_command(args: TrainArgs) -> Result<(), Failure> {
    let spec = TrainInput {
        game: args.game.input(),
        episodes: args.episodes,
        max_episodes: args.max_episodes,
        seed: args.seed,
        gamma: args.gamma,
        alpha: args.alpha,
        alpha_decay: args.alpha_decay,
        beta: args.beta,
        beta_final: args.beta_final,
        tol: args.tol,
    }
    .resolve(u64::MAX)?
    .to_spec();
    if let Some(path) = &args.out {
        writable(path, "--out")?;
    }
    let progress = Progress::new(args.quiet);
    let result = train(&spec, |log| {
        if log.episode % 50 == 0 {
            let total = spec.episodes.max(log.episode + 1);
            progress.set(log.episode + 1, total, format!("train |delta w| {:.1e}", log.delta_w));
        }
    })?;
    progress.finish();
    if let Some(path) = &args.out {
        write_json(path, &result)?;
    }
    let summary = TrainingSummary::of(&result.log);
    if args.json {
        print_json(&serde_json::json!({
            "w": result.w,
            "converged": result.converged,
            "episodes": result.episodes,
            "last_delta_w": result.last_delta_w,
            "summary": summary,
        }))
    } else {
        print!("{}", report::training_summary(&result, &summary));
        if let Some(path) = &args.out {
            println!("wrote {}", path.display());
        }
        Ok(())
    }
}

fn reproduce(args: ReproduceArgs) -> Result<(), Failure> {
    let spec = ReproduceSpec {
        episodes: args.episodes,
        seed: args.seed,
        train_seeds: args.train_seeds,
        training_episodes: args.training_episodes,
        capture_check: args.capture_check,
    };
    let pool = thread_pool(args.threads)?;
    let progress = Progress::new(args.quiet);
    if args.readings {
        let readings = pool
            .install(|| {
                pegq::experiments::reproduce_readings(&spec, |name, done, total| {
                    progress.set(done, total, name.to_string());
                })
            })
            .map_err(reproduce_failure)?;
        progress.finish();
        if args.json {
            return print_json(&readings);
        }
        for r in &readings {
            println!("{}", report::readings_table(r));
        }
        return Ok(());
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

fn bench(args: BenchArgs) -> Result<(), Failure> {
    if args.decisions == 0 || args.episodes == 0 {
        return Err(Failure::Usage("--decisions and --episodes must be at least 1".into()));
    }
    let weights = match &args.weights {
        Some(path) => read_weights(path)?,
        None => train(&TrainingSpec::paper(), |_| {})?.w,
    };
    let spec = pegq::bench::BenchSpec {
        pursuers: args.pursuers,
        decisions: args.decisions,
        episodes: args.episodes,
        ..pegq::bench::BenchSpec::standard(weights)
    };
    if let Some(path) = &args.svg {
        writable(path, "--svg")?;
    }
    let report = pegq::bench::run(&spec)?;
    if let Some(path) = &args.svg {
        let picture = pegq::charts::cost_svg(&report.decision).map_err(|e| Failure::Runtime(e.to_string()))?;
        std::fs::write(path, picture).map_err(|e| Failure::Runtime(format!("cannot write {}: {e}", path.display())))?;
    }
    if args.json {
        print_json(&report)
    } else {
        print!("{}", pegq::bench::render(&report));
        Ok(())
    }
}

fn study(args: StudyArgs) -> Result<(), Failure> {
    let text = std::fs::read_to_string(&args.spec)
        .map_err(|e| Failure::Usage(format!("--spec: cannot read {}: {e}", args.spec.display())))?;
    let value: serde_json::Value = pegq::domain::params::strict_json(text.as_bytes())
        .map_err(|e| Failure::Usage(format!("--spec: {} is not JSON: {e}", args.spec.display())))?;
    let serde_json::Value::Object(object) = value else {
        return Err(Failure::Usage("--spec: the study must be a JSON object".into()));
    };
    let input = StudyInput::from_json(object).map_err(|e| Failure::Usage(format!("--spec: {e}")))?;
    if !input.weights_ids().is_empty() {
        return Err(Failure::Usage("--spec: weights_ids name stored weights, which only the server has".into()));
    }
    let params = input.resolve(&[], u64::MAX).map_err(|e| Failure::Usage(format!("--spec: {e}")))?;
    if let Some(path) = &args.csv {
        if same_file(path, &args.spec) {
            return Err(Failure::Usage(format!(
                "--csv: {} is the study's --spec; writing the table there would destroy the spec",
                path.display()
            )));
        }
        writable(path, "--csv")?;
    }
    let pool = thread_pool(args.threads)?;
    let progress = Progress::new(args.quiet);
    let cells = pool
        .install(|| {
            pegq::experiments::run_study(&params, |done, total| {
                progress.set(done, total, "study");
            })
        })
        .map_err(|e| Failure::Runtime(e.to_string()))?;
    progress.finish();
    if let Some(path) = &args.csv {
        std::fs::write(path, pegq::domain::study::cells_csv(&params.vary, &cells))
            .map_err(|e| Failure::Runtime(format!("cannot write {}: {e}", path.display())))?;
    }
    if args.json {
        print_json(&serde_json::json!({ "spec": params, "cells": cells }))
    } else {
        print!("{}", report::study_tables(&params, &cells));
        Ok(())
    }
}

fn solve_game(matrix: &str) -> Result<(), Failure> {
    let rows: Vec<Vec<f64>> = serde_json::from_str(matrix)
        .map_err(|e| Failure::Usage(format!("--matrix: not a JSON array of rows of numbers: {e}")))?;
    let matrix = PayoffMatrix::from_rows(&rows).map_err(|e| Failure::Usage(format!("--matrix: {e}")))?;
    let solution = solve(&matrix).map_err(|e| Failure::Runtime(e.to_string()))?;
    println!("{}", serde_json::to_string(&solution).map_err(|e| Failure::Runtime(e.to_string()))?);
    Ok(())
}
