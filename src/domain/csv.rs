//! CSV exports (RFC 4180, one header row, numbers as Rust prints them: the shortest text that
//! reads back as the same `f64`). Pure writers over records, so the server can stream them a
//! chunk at a time and the tests can check them without a server.

use std::fmt::Write;

use crate::engine::dynamics::Outcome;
use crate::engine::episode::InitialConditions;
use crate::engine::evaluation::EpisodeRecord;
use crate::engine::policy::Method;
use crate::engine::training::EpisodeLog;

/// Quote a CSV field when it needs it (RFC 4180).
pub fn field(text: &str) -> String {
    if text.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_string()
    }
}

/// One method's three columns of an [`EpisodesTable`]: `{label}_outcome`, `{label}_stages`,
/// `{label}_final_time`, read from the games of `method` in the `source`-th list of records.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeColumns {
    pub label: String,
    pub source: usize,
    pub method: Method,
}

/// The wide table of an evaluation's games: one row per game, its initial positions, then
/// `{label}_outcome`, `{label}_stages` and `{label}_final_time` for each method (an evaluation
/// job's policies beside its methods, as `policy:NAME`), so that a paired analysis needs no
/// join. A method whose game is not stored (a running or cancelled evaluation) leaves its
/// three cells empty.
#[derive(Clone, Debug)]
pub struct EpisodesTable {
    columns: Vec<EpisodeColumns>,
    /// Pursuer position columns: the most of any game the file holds (fewer leave the rest
    /// empty).
    pursuers: usize,
    /// Names of columns before `index` (a study's cell and varied values), whose values each
    /// row is given.
    lead: Vec<String>,
}

impl EpisodesTable {
    /// Columns for `methods` (in this order) of one evaluation's games with `pursuers`
    /// pursuers.
    pub fn new(methods: Vec<Method>, pursuers: usize) -> Self {
        let columns =
            methods.into_iter().map(|method| EpisodeColumns { label: method.to_string(), source: 0, method }).collect();
        Self { columns, pursuers, lead: Vec::new() }
    }

    /// Columns read from several evaluations of the same games.
    pub fn with_columns(columns: Vec<EpisodeColumns>, pursuers: usize) -> Self {
        Self { columns, pursuers, lead: Vec::new() }
    }

    /// The table with columns `lead` before `index` (see [`Self::write_led`]).
    pub fn with_lead(self, lead: Vec<String>) -> Self {
        Self { lead, ..self }
    }

    pub fn header(&self) -> String {
        let mut out: String = self.lead.iter().map(|name| field(name) + ",").collect();
        out.push_str("index,evader_x,evader_y,target_x,target_y");
        for p in 1..=self.pursuers {
            let _ = write!(out, ",pursuer{p}_x,pursuer{p}_y");
        }
        for c in &self.columns {
            let label = &c.label;
            let _ = write!(out, ",{}", field(&format!("{label}_outcome")));
            let _ = write!(out, ",{},{}", field(&format!("{label}_stages")), field(&format!("{label}_final_time")));
        }
        out.push('\n');
        out
    }

    /// Append the rows of the games in `episodes` (one evaluation's, sorted by index, any
    /// methods; those not in the table are ignored) to `out`. A game is written when one of
    /// the table's methods played it and, if `outcome` is given, one of them ended with it.
    pub fn write_rows(
        &self,
        out: &mut String,
        episodes: &[EpisodeRecord],
        outcome: Option<Outcome>,
        initial_conditions: impl Fn(u64) -> InitialConditions,
    ) {
        self.write_sources(out, &[episodes], outcome, initial_conditions);
    }

    /// [`Self::write_rows`] over the records of several evaluations of the same games (each
    /// sorted by index), the columns reading each from its `source`.
    pub fn write_sources(
        &self,
        out: &mut String,
        sources: &[&[EpisodeRecord]],
        outcome: Option<Outcome>,
        initial_conditions: impl Fn(u64) -> InitialConditions,
    ) {
        self.write_led(out, "", sources, outcome, initial_conditions);
    }

    /// [`Self::write_sources`], each row opening with `lead`: the values of the lead columns,
    /// CSV fields each followed by a comma.
    pub fn write_led(
        &self,
        out: &mut String,
        lead: &str,
        sources: &[&[EpisodeRecord]],
        outcome: Option<Outcome>,
        initial_conditions: impl Fn(u64) -> InitialConditions,
    ) {
        let mut games: std::collections::BTreeMap<u64, Vec<Option<&EpisodeRecord>>> = Default::default();
        for (source, records) in sources.iter().enumerate() {
            for record in records.iter() {
                let slot = self.columns.iter().position(|c| c.source == source && c.method == record.method);
                if let Some(slot) = slot {
                    games.entry(record.index).or_insert_with(|| vec![None; self.columns.len()])[slot] = Some(record);
                }
            }
        }
        for (index, cells) in games {
            let mut played = cells.iter().flatten();
            let wanted = match outcome {
                Some(o) => played.any(|r| r.outcome == o),
                None => true,
            };
            if !wanted {
                continue;
            }
            let ic = initial_conditions(index);
            out.push_str(lead);
            let _ = write!(out, "{index},{},{},{},{}", ic.evader[0], ic.evader[1], ic.target[0], ic.target[1]);
            for p in 0..self.pursuers.max(ic.pursuers.len()) {
                match ic.pursuers.get(p) {
                    Some(p) => {
                        let _ = write!(out, ",{},{}", p[0], p[1]);
                    }
                    None => out.push_str(",,"),
                }
            }
            for cell in &cells {
                match cell {
                    Some(r) => {
                        let _ = write!(out, ",{},{},{}", r.outcome, r.stages, r.final_time);
                    }
                    None => out.push_str(",,,"),
                }
            }
            out.push('\n');
        }
    }
}

/// The columns of a training log, one row per episode.
pub const TRAINING_LOG_HEADER: &str = "episode,outcome,stages,return,delta_w,w0,w1,w2,w3,loss\n";

/// Append one training-log row (the linear weights and the loss are empty where the learner
/// has none).
pub fn write_training_log_row(out: &mut String, e: &EpisodeLog) {
    let _ = write!(out, "{},{},{},{},{}", e.episode, e.outcome, e.stages, e.episode_return, e.delta_w);
    match e.weights {
        Some(w) => {
            let _ = write!(out, ",{},{},{},{}", w[0], w[1], w[2], w[3]);
        }
        None => out.push_str(",,,,"),
    }
    match e.loss {
        Some(loss) => {
            let _ = writeln!(out, ",{loss}");
        }
        None => out.push_str(",\n"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(index: u64, method: Method, outcome: Outcome, stages: u32) -> EpisodeRecord {
        EpisodeRecord { index, method, outcome, stages, final_time: f64::from(stages) * 0.1, decision_ns: 7 }
    }

    fn ic(index: u64) -> InitialConditions {
        let x = index as f64;
        InitialConditions { evader: [x, 0.5], pursuers: vec![[1.0, 2.0], [3.0, x]], target: [9.0, 0.25] }
    }

    #[test]
    fn one_row_per_game_with_every_method_side_by_side() {
        let table = EpisodesTable::new(vec![Method::M1, Method::M3], 2);
        assert_eq!(
            table.header(),
            "index,evader_x,evader_y,target_x,target_y,pursuer1_x,pursuer1_y,pursuer2_x,pursuer2_y,\
             m1_outcome,m1_stages,m1_final_time,m3_outcome,m3_stages,m3_final_time\n"
        );
        let episodes = [
            record(0, Method::M1, Outcome::Captured, 10),
            record(0, Method::M2, Outcome::Reached, 11),
            record(0, Method::M3, Outcome::Reached, 12),
            record(2, Method::M3, Outcome::Timeout, 3),
            record(3, Method::M2, Outcome::Captured, 5),
        ];
        let mut out = String::new();
        table.write_rows(&mut out, &episodes, None, ic);
        // Game 3 was played by M-2 only, which is not in the table; game 2 lacks M-1.
        assert_eq!(
            out,
            "0,0,0.5,9,0.25,1,2,3,0,captured,10,1,reached,12,1.2000000000000002\n\
             2,2,0.5,9,0.25,1,2,3,2,,,,timeout,3,0.30000000000000004\n"
        );
        let mut captured = String::new();
        table.write_rows(&mut captured, &episodes, Some(Outcome::Captured), ic);
        assert!(captured.starts_with("0,") && captured.lines().count() == 1, "{captured}");
    }

    #[test]
    fn training_log_rows_leave_absent_values_empty() {
        let mut out = String::from(TRAINING_LOG_HEADER);
        let linear = EpisodeLog {
            episode: 4,
            outcome: Outcome::Reached,
            stages: 9,
            episode_return: -1.5,
            delta_w: 0.25,
            weights: Some([1.0, 2.0, 3.0, 4.5]),
            loss: None,
        };
        write_training_log_row(&mut out, &linear);
        write_training_log_row(&mut out, &EpisodeLog { weights: None, loss: Some(0.125), ..linear });
        let rows: Vec<&str> = out.lines().collect();
        assert_eq!(rows[1], "4,reached,9,-1.5,0.25,1,2,3,4.5,");
        assert_eq!(rows[2], "4,reached,9,-1.5,0.25,,,,,0.125");
        assert!(rows.iter().all(|r| r.split(',').count() == 10));
    }

    #[test]
    fn fields_with_separators_are_quoted() {
        assert_eq!(field("plain"), "plain");
        assert_eq!(field("a,b"), "\"a,b\"");
        assert_eq!(field("say \"hi\""), "\"say \"\"hi\"\"\"");
    }
}
