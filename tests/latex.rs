//! `GET /v1/studies/{id}/table.tex` and `pegq study --latex`: the study's rates and paired
//! tests as LaTeX that compiles with pdflatex (booktabs, longtable), holding the JSON's
//! numbers, the same from the server and the command line.

mod common;

use common::*;
use serde_json::json;

/// pdflatex, or None with a notice where it is missing, unless `PEGQ_REQUIRE_LATEX=1` (set by
/// `.ci/run`, which installs it), which makes that a failure.
fn pdflatex() -> Option<&'static str> {
    let found = std::process::Command::new("pdflatex").arg("--version").output().is_ok_and(|o| o.status.success());
    match (found, std::env::var("PEGQ_REQUIRE_LATEX").as_deref() == Ok("1")) {
        (true, _) => Some("pdflatex"),
        (false, false) => {
            eprintln!("SKIPPED: no pdflatex (apt-get install texlive-latex-recommended); set PEGQ_REQUIRE_LATEX=1 to fail instead");
            None
        }
        (false, true) => panic!("PEGQ_REQUIRE_LATEX=1 but pdflatex is not installed"),
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn a_studys_latex_tables_compile_and_hold_its_numbers() {
    let Some(pdflatex) = pdflatex() else { return };
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &[]);
    let c = client();
    let spec = json!({"name": "relay_pursuit & 50% #1", "episodes": 100, "seed": 2, "methods": ["m1", "m2", "seek"],
        "vary": {"pursuers": [2, 3]}, "train": {"seeds": 2, "episodes": 40}});
    let (status, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "study", "params": spec})).await;
    assert_eq!(status, 202, "{job}");
    let job = wait_finished(&c, &s, job["id"].as_i64().unwrap()).await;
    let id = job["result"]["study_id"].as_i64().unwrap();
    let (_, study) = get(&c, s.url(&format!("/v1/studies/{id}"))).await;
    let r = exchange(c.get(s.url(&format!("/v1/studies/{id}/table.tex")))).await;
    assert_eq!(r.headers()["content-type"], "text/x-tex; charset=utf-8");
    let tex = r.text();

    // The numbers are the JSON's: M-2's captured rate of cell 1 with its Wilson interval, and
    // M-1's mean over its two seeds with the t-interval.
    let m2 = &study["cells"][1]["methods"]["m2"]["captured"];
    let pct = |v: &serde_json::Value| format!("{:.1}", 100.0 * v.as_f64().unwrap());
    let expected = format!("{} [{}, {}]", pct(&m2["rate"]), pct(&m2["ci95"][0]), pct(&m2["ci95"][1]));
    assert!(tex.lines().any(|l| l.starts_with("3 & ") && l.contains(&expected)), "{expected} not in\n{tex}");
    let m1 = &study["cells"][0]["methods"]["m1"]["spread"]["reached"];
    let expected = format!("{} [{}, {}]$^\\dagger$", pct(&m1["mean"]), pct(&m1["ci95"][0]), pct(&m1["ci95"][1]));
    assert!(tex.contains(&expected), "{expected} not in\n{tex}");
    assert!(tex.contains("relay\\_pursuit \\& 50\\% \\#1"), "the name is escaped");
    let tests: usize = study["cells"].as_array().unwrap().iter().map(|c| c["paired"].as_array().unwrap().len()).sum();
    let rows = tex.split("\\endfoot").nth(1).unwrap().lines().filter(|l| l.ends_with("\\\\")).count();
    assert_eq!(rows, tests, "a row per paired test");

    // It compiles.
    std::fs::write(dir.path().join("table.tex"), &tex).unwrap();
    let document = "\\documentclass{article}\n\\usepackage{booktabs,longtable}\n\\begin{document}\n\\input{table}\n\\end{document}\n";
    std::fs::write(dir.path().join("paper.tex"), document).unwrap();
    let out = std::process::Command::new(pdflatex)
        .args(["-interaction=nonstopmode", "-halt-on-error", "paper.tex"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert!(out.status.success(), "pdflatex failed:\n{}", String::from_utf8_lossy(&out.stdout));
    assert!(std::fs::metadata(dir.path().join("paper.pdf")).unwrap().len() > 1000);

    // Its pictures go into the paper as PDF and as PNG, each at the size the SVG states.
    figures_print_at_their_size(&c, &s, id, dir.path(), pdflatex).await;

    // pegq study --latex writes the same tables.
    let spec_path = dir.path().join("study.json");
    std::fs::write(&spec_path, spec.to_string()).unwrap();
    let file = dir.path().join("cli.tex");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_pegq"))
        .args(["study", "--spec", spec_path.to_str().unwrap(), "--latex", file.to_str().unwrap(), "--quiet"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(std::fs::read_to_string(&file).unwrap(), tex, "the CLI's tables differ from the server's");
}

/// pdfTeX, a reader independent of the server, places each print form of a study's pictures:
/// the PDF at its MediaBox and the PNG at its stated 300 dpi both come out at the SVG's size
/// (96 px to the inch), as `\typeout` of the placed box reports.
async fn figures_print_at_their_size(
    c: &reqwest::Client,
    s: &ServerProcess,
    id: i64,
    dir: &std::path::Path,
    pdflatex: &str,
) {
    let mut body = String::new();
    let mut expected = Vec::new();
    for (name, route) in [("plot", "plot.svg?x=pursuers&outcome=captured"), ("training", "training.svg")] {
        let url = s.url(&format!("/v1/studies/{id}/{route}"));
        let svg = exchange(c.get(&url)).await.text();
        let doc = roxmltree::Document::parse(&svg).unwrap();
        let px = |a: &str| doc.root_element().attribute(a).unwrap().parse::<f64>().unwrap();
        for format in ["pdf", "png"] {
            let join = if url.contains('?') { '&' } else { '?' };
            let print = exchange(c.get(format!("{url}{join}format={format}"))).await;
            let file = format!("{name}.{format}");
            std::fs::write(dir.join(&file), print.bytes()).unwrap();
            body.push_str(&format!("\\sbox0{{\\includegraphics{{{file}}}}}\\typeout{{placed {file}: \\the\\wd0 \\space\\the\\ht0}}\\usebox0\n"));
            // TeX points: 72.27 to the inch.
            expected.push((file, px("width") / 96.0 * 72.27, px("height") / 96.0 * 72.27));
        }
    }
    let document = format!("\\pdfminorversion=7\n\\documentclass{{article}}\n\\usepackage{{graphicx}}\n\\begin{{document}}\n{body}\\end{{document}}\n");
    std::fs::write(dir.join("figures.tex"), document).unwrap();
    let out = std::process::Command::new(pdflatex)
        .args(["-interaction=nonstopmode", "-halt-on-error", "figures.tex"])
        .current_dir(dir)
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "pdflatex failed on the figures:\n{log}");
    for (file, width, height) in expected {
        let line = log
            .lines()
            .find_map(|l| l.strip_prefix(&format!("placed {file}: ")))
            .unwrap_or_else(|| panic!("{file}: {log}"));
        // pdfTeX may go on with its own note of the file on the same line.
        let placed: Vec<f64> = line
            .split_whitespace()
            .take(2)
            .map(|v| v.trim_end_matches("pt").parse().unwrap_or_else(|_| panic!("{file}: {line}")))
            .collect();
        // Half a pixel at 300 dpi is 0.12 pt: the PNG's size is whole pixels.
        assert!(
            (placed[0] - width).abs() < 0.25 && (placed[1] - height).abs() < 0.25,
            "{file}: placed {line}, the SVG is {width:.2}pt x {height:.2}pt"
        );
    }
}
