//! `pegq study`: a grid of settings with M-1 over training seeds and paired tests, from the
//! same spec `POST /v1/jobs {"kind":"study"}` takes.

use std::path::{Path, PathBuf};

use clap::Args;
use pegq::charts::{render, study_rate_heatmap, study_rate_plot, PictureFormat};
use pegq::domain::json::strict_json;
use pegq::domain::study::{cells_csv, paired_csv, study_table_tex, CellResult, StudyInput, StudyParams};
use pegq::engine::dynamics::Outcome;
use pegq::jobs::Threads;
use pegq::lab::experiments::run_study;
use pegq::lab::report;

use super::policy_args::StudyPolicyArgs;
use super::{print_json, same_file, thread_pool, writable, write_file, Failure, Progress};

#[derive(Args)]
pub struct StudyArgs {
    /// A JSON file holding the study, e.g. {"vary":{"pursuers":[4,5]},"train":{"seeds":3},
    /// "episodes":1000} (docs/studies/ has the paper's).
    #[arg(long, value_name = "FILE")]
    spec: PathBuf,
    /// Print the results as JSON.
    #[arg(long)]
    json: bool,
    /// Also write one CSV row per cell and method (and training seed for M-1) to this file.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Also write one CSV row per paired test (McNemar p and its Holm adjustment over the
    /// study's tests) to this file.
    #[arg(long, value_name = "FILE")]
    paired_csv: Option<PathBuf>,
    /// Also write the study as LaTeX tables (booktabs, longtable) to this file: every cell's
    /// captured and reached rates with their intervals, and the paired tests.
    #[arg(long, value_name = "FILE")]
    latex: Option<PathBuf>,
    /// Also draw the study's pictures into this directory (created if missing), as the server
    /// draws them: `{parameter}-{outcome}.svg` per varied parameter and `heatmap-{outcome}.svg`
    /// over the first two (the others at their first value), for captured and reached.
    #[arg(long, value_name = "DIR")]
    svg: Option<PathBuf>,
    /// The pictures' format in --svg's directory: svg, pdf (vector, fonts embedded) or png
    /// (300 dpi), drawn as the server's `?format=` draws them.
    #[arg(long, value_name = "FORMAT", default_value = "svg", requires = "svg")]
    format: PictureFormat,
    /// Worker threads [all cores; at most 1024].
    #[arg(long)]
    threads: Option<Threads>,
    /// No progress bar (it shows only when stderr is a terminal anyway).
    #[arg(long)]
    quiet: bool,
    #[command(flatten)]
    policies: StudyPolicyArgs,
}

pub fn run(args: StudyArgs) -> Result<(), Failure> {
    let text = std::fs::read_to_string(&args.spec)
        .map_err(|e| Failure::Usage(format!("--spec: cannot read {}: {e}", args.spec.display())))?;
    let value: serde_json::Value = strict_json(text.as_bytes())
        .map_err(|e| Failure::Usage(format!("--spec: {} is not JSON: {e}", args.spec.display())))?;
    let serde_json::Value::Object(object) = value else {
        return Err(Failure::Usage("--spec: the study must be a JSON object".into()));
    };
    let input = StudyInput::from_json(object).map_err(|e| Failure::Usage(format!("--spec: {e}")))?;
    if !input.weights_ids().is_empty() {
        return Err(Failure::Usage("--spec: weights_ids name stored weights, which only the server has".into()));
    }
    if input.policies.is_some() {
        return Err(Failure::Usage(
            "--spec: policies name stored ONNX models by id, which only the server has; play files with --policy NAME=FILE"
                .into(),
        ));
    }
    let mut params = input.resolve(&[], u64::MAX).map_err(|e| Failure::Usage(format!("--spec: {e}")))?;
    let (played, models) = args.policies.read()?;
    params.play_policies(played).map_err(|e| Failure::Usage(format!("--policy: {}", e.message)))?;
    for (path, flag) in [(&args.csv, "--csv"), (&args.paired_csv, "--paired-csv"), (&args.latex, "--latex")] {
        let Some(path) = path else { continue };
        if same_file(path, &args.spec) {
            return Err(Failure::Usage(format!(
                "{flag}: {} is the study's --spec; writing the table there would destroy the spec",
                path.display()
            )));
        }
        writable(path, flag)?;
    }
    if let Some(dir) = &args.svg {
        std::fs::create_dir_all(dir)
            .map_err(|e| Failure::Usage(format!("--svg: cannot make the directory {}: {e}", dir.display())))?;
    }
    let pool = thread_pool(args.threads)?;
    let progress = Progress::new(args.quiet);
    let cells = pool
        .install(|| run_study(&params, &models, |done, total, phase| progress.set(done, total, phase.to_string())))
        .map_err(Failure::runtime)?;
    progress.finish();
    if let Some(path) = &args.csv {
        write_file(path, cells_csv(&params.vary, &cells))?;
    }
    if let Some(path) = &args.paired_csv {
        write_file(path, paired_csv(&params.vary, &cells))?;
    }
    if let Some(path) = &args.latex {
        write_file(path, study_table_tex(&params, &cells))?;
    }
    if let Some(dir) = &args.svg {
        draw_pictures(dir, &params, &cells, args.format)?;
    }
    if args.json {
        print_json(&serde_json::json!({ "spec": params, "cells": cells }))
    } else {
        print!("{}", report::study_tables(&params, &cells));
        Ok(())
    }
}

/// The study's plots and heatmaps into `dir` in `format` (see `--svg`).
fn draw_pictures(dir: &Path, params: &StudyParams, cells: &[CellResult], format: PictureFormat) -> Result<(), Failure> {
    let title = params.setting_title();
    let varied: Vec<&String> = params.vary.keys().collect();
    let write = |name: String, svg: String| {
        write_file(&dir.join(format!("{name}.{format}")), render(svg, format).map_err(Failure::runtime)?)
    };
    for outcome in [Outcome::Captured, Outcome::Reached] {
        for x in &varied {
            write(
                format!("{x}-{outcome}"),
                study_rate_plot(&title, &params.vary, cells, x, outcome).map_err(Failure::runtime)?,
            )?;
        }
        if let [x, y, rest @ ..] = varied.as_slice() {
            let at = rest.iter().filter_map(|k| Some(((*k).clone(), params.vary[*k].first()?.clone()))).collect();
            let svg =
                study_rate_heatmap(&title, &params.vary, cells, (x, y), outcome, &at).map_err(Failure::runtime)?;
            write(format!("heatmap-{outcome}"), svg)?;
        }
    }
    Ok(())
}
