//! A study as LaTeX a paper can `\input`: a booktabs table of every cell's captured and
//! reached rates with their 95% intervals (a learner's over its training seeds), and the
//! paired tests as a longtable.

use std::fmt::Write;

use super::{display_label, value_text, CellResult, StudyParams};
use crate::engine::dynamics::Outcome;
use crate::engine::stats::{Rate, Spread};
use crate::engine::study::PAIRED_OUTCOMES;

/// What the file needs in the document's preamble.
pub const LATEX_PACKAGES: &str = "booktabs, longtable";

/// Text with LaTeX's special characters escaped.
pub fn latex_escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' | '%' | '$' | '#' | '_' | '{' | '}' => {
                out.push('\\');
                out.push(c);
            }
            '~' => out.push_str("\\textasciitilde{}"),
            '^' => out.push_str("\\textasciicircum{}"),
            '\\' => out.push_str("\\textbackslash{}"),
            c if c.is_control() => {}
            c => out.push(c),
        }
    }
    out
}

/// A p-value as a paper prints it: four decimals, or a power of ten below 0.0001.
fn latex_p(p: f64) -> String {
    if p >= 1e-4 {
        return format!("{p:.4}");
    }
    if p == 0.0 {
        return "$<10^{-300}$".into();
    }
    let exponent = p.log10().floor();
    let mantissa = p / 10f64.powf(exponent);
    format!("${mantissa:.1}\\times10^{{{exponent}}}$")
}

/// A rate with its interval, in percent: `12.6 [10.7, 14.8]`.
fn interval(rate: f64, [lo, hi]: [f64; 2]) -> String {
    format!("{:.1} [{:.1}, {:.1}]", 100.0 * rate, 100.0 * lo, 100.0 * hi)
}

/// A method's rate of `outcome` in a cell: a learner's mean over its seeds with the
/// t-interval (marked), anything else its Wilson interval.
fn cell_rate(stats: &serde_json::Value, outcome: Outcome) -> String {
    let spread = stats.get("spread").and_then(|s| serde_json::from_value::<Spread>(s[outcome.as_str()].clone()).ok());
    match spread.and_then(|s| Some((s.mean, s.ci95?))) {
        Some((mean, bounds)) => format!("{}$^\\dagger$", interval(mean, bounds)),
        None => serde_json::from_value::<Rate>(stats[outcome.as_str()].clone())
            .map_or_else(|_| "--".into(), |r| interval(r.rate, r.ci95)),
    }
}

/// The study's tables (see the module): rates by cell, then its paired tests with Holm's
/// adjustment (call [`super::adjust_holm`] on `cells` first).
pub fn study_table_tex(params: &StudyParams, cells: &[CellResult]) -> String {
    let mut out = String::new();
    let varied: Vec<&String> = params.vary.keys().collect();
    let mut methods: Vec<&String> = Vec::new();
    for m in cells.iter().flat_map(|c| c.methods.keys()) {
        if !methods.contains(&m) {
            methods.push(m);
        }
    }
    let name = latex_escape(&params.name);
    let _ = writeln!(
        out,
        "% Study '{}' from pegq: {} cells, {} games each, seed {}.",
        params.name.replace('\n', " "),
        params.cells,
        params.episodes,
        params.seed
    );
    let _ = writeln!(out, "% Needs \\usepackage{{{LATEX_PACKAGES}}}.");
    for outcome in PAIRED_OUTCOMES {
        let columns = "l".repeat(varied.len().max(1)) + &"r".repeat(methods.len());
        let _ = writeln!(out, "\\begin{{table}}[ht]\n\\centering\n\\small");
        let _ = writeln!(
            out,
            "\\caption{{{name}: {} rate (\\%) with 95\\% intervals, {} games per cell. $^\\dagger$Mean over training seeds with its t-interval; otherwise Wilson.}}",
            outcome.as_str(),
            params.episodes
        );
        let _ = writeln!(out, "\\begin{{tabular}}{{{columns}}}\n\\toprule");
        let mut head: Vec<String> = varied.iter().map(|k| latex_escape(k)).collect();
        if head.is_empty() {
            head.push("cell".into());
        }
        head.extend(methods.iter().map(|m| latex_escape(&display_label(m))));
        let _ = writeln!(out, "{} \\\\\n\\midrule", head.join(" & "));
        for cell in cells {
            let mut row: Vec<String> = varied
                .iter()
                .map(|k| cell.setting.get(*k).map_or_else(String::new, |v| latex_escape(&value_text(v))))
                .collect();
            if row.is_empty() {
                row.push(cell.index.to_string());
            }
            row.extend(
                methods.iter().map(|m| cell.methods.get(*m).map_or_else(|| "--".into(), |s| cell_rate(s, outcome))),
            );
            let _ = writeln!(out, "{} \\\\", row.join(" & "));
        }
        let _ = writeln!(out, "\\bottomrule\n\\end{{tabular}}\n\\end{{table}}\n");
    }
    paired_longtable(&mut out, &name, cells);
    out
}

/// The paired tests: one row each, with the cell, the pair, the discordant counts and p.
fn paired_longtable(out: &mut String, name: &str, cells: &[CellResult]) {
    let tests: Vec<(usize, &super::PairedTest)> =
        cells.iter().flat_map(|c| c.paired.iter().map(|t| (c.index, t))).collect();
    if tests.is_empty() {
        return;
    }
    let _ = writeln!(out, "\\begin{{longtable}}{{rllrrrrr}}");
    let _ = writeln!(
        out,
        "\\caption{{{name}: exact two-sided McNemar tests on the same games, Holm-adjusted over all {} tests.}} \\\\",
        tests.len()
    );
    let head = "\\toprule\ncell & a & b & outcome & $a$ only & $b$ only & $p$ & Holm $p$ \\\\\n\\midrule";
    let _ = writeln!(out, "{head}\n\\endfirsthead\n{head}\n\\endhead\n\\bottomrule\n\\endfoot");
    for (cell, t) in tests {
        let seed = t.train_seed.map_or_else(String::new, |s| format!(" (seed {s})"));
        let _ = writeln!(
            out,
            "{cell} & {}{seed} & {} & {} & {} & {} & {} & {} \\\\",
            latex_escape(&display_label(&t.a)),
            latex_escape(&display_label(&t.b)),
            t.outcome.as_str(),
            t.a_only,
            t.b_only,
            latex_p(t.p_value),
            t.p_holm.map_or_else(|| "--".into(), latex_p)
        );
    }
    let _ = writeln!(out, "\\end{{longtable}}");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn special_characters_are_escaped_and_small_p_values_are_powers_of_ten() {
        assert_eq!(
            latex_escape("a_b & 50% #1 {x} ~^\\"),
            "a\\_b \\& 50\\% \\#1 \\{x\\} \\textasciitilde{}\\textasciicircum{}\\textbackslash{}"
        );
        assert_eq!(latex_p(0.0312), "0.0312");
        assert_eq!(latex_p(3.2e-7), "$3.2\\times10^{-7}$");
        assert_eq!(interval(0.126, [0.107, 0.148]), "12.6 [10.7, 14.8]");
    }
}
