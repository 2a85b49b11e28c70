//! `/ui/studies/{id}`: a study's plots, heatmap, cells and paired tests.

use askama::Template;
use axum::extract::{Path, State};
use serde_json::Value;

use super::common::{choices, chosen, percent, Choice};
use super::jobs::{job_row, JobRow};
use super::PageQuery;
use super::{Page, PageResult};
use crate::domain::study::{display_label, CellResult, PairedTest, SeedTest};
use crate::engine::dynamics::Outcome;
use crate::engine::stats::{Rate, Spread};
use crate::server::error::ApiError;
use crate::server::handlers::pictures;
use crate::server::query::QueryParams;
use crate::server::AppState;

struct CellRow {
    index: usize,
    finished: bool,
    values: Vec<String>,
    rates: Vec<String>,
    evaluations: Vec<i64>,
}

struct TestRow {
    cell: usize,
    a: String,
    b: String,
    outcome: &'static str,
    a_only: u64,
    b_only: u64,
    p_value: String,
    p_holm: String,
    /// The exact values, for the cell's tooltip.
    p_exact: String,
    significant: bool,
    seed: String,
}

/// A select of a filter form whose options are data (a study's values, its method pairs).
struct Select {
    name: String,
    options: Vec<(String, bool)>,
}

/// The family-wise level the page marks Holm-adjusted p-values against.
const SIGNIFICANCE: f64 = 0.05;

/// A p-value in plain notation: four decimals, "< 0.0001" below (the exact value is in the
/// JSON, the CSV and the cell's tooltip).
fn plain_p(p: f64) -> String {
    if p < 1e-4 {
        "< 0.0001".into()
    } else {
        let text = format!("{p:.4}");
        text.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

#[derive(Template)]
#[template(path = "study.html", config = "src/server/pages/askama.toml")]
struct StudyPage {
    id: i64,
    name: String,
    job: JobRow,
    outcomes: Vec<Choice>,
    outcome: &'static str,
    /// (varied parameter, its plot).
    plots: Vec<(String, String)>,
    heatmap: Option<String>,
    /// M-1's training over seeds, per learner (None when the study trained nothing).
    training: Option<String>,
    /// A select per varied parameter the heatmap does not show.
    slices: Vec<Select>,
    varied: Vec<String>,
    methods: Vec<(String, String)>,
    cells: Vec<CellRow>,
    pairs: Select,
    test_outcomes: Vec<Choice>,
    only_significant: bool,
    tests_total: usize,
    tests: Vec<TestRow>,
    seed_tests: Vec<SeedRow>,
}

/// A row of the tests over training seeds.
struct SeedRow {
    cell: usize,
    a: String,
    b: String,
    outcome: &'static str,
    seeds: usize,
    a_higher: usize,
    b_higher: usize,
    ties: usize,
    mean_difference: String,
    sign_p: String,
    wilcoxon_p: String,
    smallest_p: String,
    sign_holm: String,
    wilcoxon_holm: String,
    significant: bool,
}

impl SeedRow {
    fn of(cell: usize, t: &SeedTest) -> SeedRow {
        let c = &t.comparison;
        let wilcoxon_holm = t.wilcoxon_p_holm.unwrap_or(c.wilcoxon_p);
        let points = |v: f64| format!("{:+.2}", 100.0 * v);
        SeedRow {
            cell,
            a: display_label(&t.a),
            b: display_label(&t.b),
            outcome: t.outcome.as_str(),
            seeds: c.seeds,
            a_higher: c.a_higher,
            b_higher: c.b_higher,
            ties: c.ties,
            mean_difference: match c.difference_ci95 {
                Some([lo, hi]) => format!("{} [{}, {}]", points(c.mean_difference), points(lo), points(hi)),
                None => points(c.mean_difference),
            },
            sign_p: plain_p(c.sign_p),
            wilcoxon_p: plain_p(c.wilcoxon_p),
            smallest_p: plain_p(c.smallest_p),
            sign_holm: plain_p(t.sign_p_holm.unwrap_or(c.sign_p)),
            wilcoxon_holm: plain_p(wilcoxon_holm),
            significant: wilcoxon_holm <= SIGNIFICANCE,
        }
    }
}

/// What the paired-test table shows: one method pair, one outcome, the significant ones.
struct TestFilter {
    pair: Option<String>,
    outcome: Option<Outcome>,
    only_significant: bool,
}

/// "M-2 vs seek": how the page names a test's pair.
fn pair_of(t: &PairedTest) -> String {
    format!("{} vs {}", display_label(&t.a), display_label(&t.b))
}

impl TestFilter {
    fn keeps(&self, t: &PairedTest) -> bool {
        self.pair.as_ref().is_none_or(|p| &pair_of(t) == p)
            && self.outcome.is_none_or(|o| t.outcome == o)
            && (!self.only_significant || t.p_holm.is_some_and(|p| p <= SIGNIFICANCE))
    }
}

impl TestRow {
    fn of(cell: usize, t: &PairedTest) -> TestRow {
        let holm = t.p_holm.unwrap_or(t.p_value);
        TestRow {
            cell,
            a: display_label(&t.a),
            b: display_label(&t.b),
            outcome: t.outcome.as_str(),
            a_only: t.a_only,
            b_only: t.b_only,
            p_value: plain_p(t.p_value),
            p_holm: plain_p(holm),
            p_exact: format!("p = {:e}, Holm-adjusted {holm:e}", t.p_value),
            significant: holm <= SIGNIFICANCE,
            seed: t.train_seed.map_or_else(|| "–".into(), |s| s.to_string()),
        }
    }
}

/// Every method label of the cells, in the order first met, with its colour.
fn method_keys(cells: &[CellResult]) -> Vec<(String, String)> {
    let palette = crate::charts::Palette::of_texts(cells.iter().flat_map(|c| c.methods.keys().map(String::as_str)));
    let mut methods: Vec<(String, String)> = Vec::new();
    for cell in cells {
        for m in cell.methods.keys() {
            if !methods.iter().any(|(name, _)| name == m) {
                methods.push((m.clone(), crate::charts::css_colour(crate::charts::rgb(palette.colour_of(m)))));
            }
        }
    }
    methods
}

/// An outcome of the game itself (a study's pictures and tests are of those), from `key`.
fn game_outcome(q: &mut QueryParams, key: &str) -> Result<Option<Outcome>, ApiError> {
    match chosen::<Outcome>(q, key)? {
        Some(Outcome::Invalid) => Err(ApiError::invalid(key, "must be captured, reached or timeout")),
        outcome => Ok(outcome),
    }
}

/// A row per cell: its varied values and each method's rate of `outcome`.
fn cell_rows(cells: &[CellResult], varied: &[String], methods: &[(String, String)], outcome: Outcome) -> Vec<CellRow> {
    let rate_text = |stats: Option<&Value>| {
        let pooled = stats
            .and_then(|s| serde_json::from_value::<Rate>(s[outcome.as_str()].clone()).ok())
            .map_or_else(|| "–".to_string(), |r| percent(&r));
        let seeds = stats
            .and_then(|s| s.get("spread"))
            .and_then(|s| serde_json::from_value::<Spread>(s[outcome.as_str()].clone()).ok());
        match seeds.as_ref().and_then(|s| Some((s.mean, s.ci95?))) {
            Some((mean, [lo, hi])) => {
                format!("{pooled} pooled · {:.1}% [{:.1}, {:.1}] over seeds", 100.0 * mean, 100.0 * lo, 100.0 * hi)
            }
            None => pooled,
        }
    };
    cells
        .iter()
        .map(|c| CellRow {
            index: c.index,
            finished: c.finished,
            values: varied
                .iter()
                .map(|k| c.setting.get(k).map_or_else(String::new, crate::charts::value_text))
                .collect(),
            rates: methods.iter().map(|(m, _)| rate_text(c.methods.get(m))).collect(),
            evaluations: c.evaluations.iter().filter_map(|e| e.evaluation_id.map(|id| id.0)).collect(),
        })
        .collect()
}

/// The method pairs of the cells' tests, in the order first met.
fn pair_names(cells: &[CellResult]) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    for t in cells.iter().flat_map(|c| &c.paired) {
        let name = pair_of(t);
        if !names.contains(&name) {
            names.push(name);
        }
    }
    names
}

/// `/ui/studies/{id}`: an outcome rate against each varied parameter, a heatmap over the first
/// two (at chosen values of the others), the cells, and the paired tests, filtered by method
/// pair, outcome and Holm-adjusted significance.
pub async fn study_page(
    State(state): State<AppState>,
    Path(id): Path<String>,
    PageQuery(mut q): PageQuery,
) -> PageResult {
    let study = pictures::find_study(&state, &id).await?;
    let outcome = game_outcome(&mut q, "outcome")?.unwrap_or(Outcome::Captured);
    let filter = TestFilter {
        pair: q.take::<String>("pair")?.filter(|p| !p.is_empty()),
        outcome: game_outcome(&mut q, "test_outcome")?,
        only_significant: match q.take::<String>("significant")?.as_deref() {
            None => false,
            Some("1" | "on") => true,
            Some(other) => {
                return Err(ApiError::invalid("significant", format!("must be 1 or on, got '{other}'")).into())
            }
        },
    };
    let varied: Vec<String> = study.params.vary.keys().cloned().collect();
    let at = match varied.as_slice() {
        [x, y, ..] => pictures::heatmap_slice(&study, (x, y), &mut q)?,
        _ => Default::default(),
    };
    q.finish()?;
    let cells = pictures::study_cells(&state, &study).await?;
    let plots = varied
        .iter()
        .map(|x| Ok((x.clone(), pictures::plot_picture(&study, &cells, x, outcome)?)))
        .collect::<Result<Vec<_>, ApiError>>()?;
    let heatmap = match varied.as_slice() {
        [x, y, ..] => Some(pictures::heatmap_picture(&study, &cells, (x, y), outcome, &at)?),
        _ => None,
    };
    let training = pictures::training_picture(&state, &study).await?;
    let slices = at
        .iter()
        .map(|(name, value)| Select {
            name: name.clone(),
            options: study.params.vary[name].iter().map(|v| (crate::charts::value_text(v), v == value)).collect(),
        })
        .collect();
    let methods = method_keys(&cells);
    let all_tests: Vec<(usize, &PairedTest)> =
        cells.iter().flat_map(|c| c.paired.iter().map(|t| (c.index, t))).collect();
    let tests = all_tests.iter().filter(|(_, t)| filter.keeps(t)).map(|&(cell, t)| TestRow::of(cell, t)).collect();
    let page = StudyPage {
        id: study.id.0,
        name: study.name.clone(),
        job: job_row(&state, study.job_id).await?,
        outcomes: choices(Outcome::OF_THE_GAME.map(Outcome::as_str), Some(outcome.as_str())),
        outcome: outcome.as_str(),
        plots,
        heatmap,
        training,
        slices,
        cells: cell_rows(&cells, &varied, &methods, outcome),
        varied,
        methods,
        pairs: Select {
            name: "pair".into(),
            options: pair_names(&cells).into_iter().map(|p| (p.clone(), Some(&p) == filter.pair.as_ref())).collect(),
        },
        test_outcomes: choices(Outcome::OF_THE_GAME.map(Outcome::as_str), filter.outcome.map(Outcome::as_str)),
        only_significant: filter.only_significant,
        tests_total: all_tests.len(),
        tests,
        seed_tests: cells.iter().flat_map(|c| c.seed_tests.iter().map(|t| SeedRow::of(c.index, t))).collect(),
    };
    Ok(Page::ok(&page))
}
