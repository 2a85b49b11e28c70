//! The shape of the code, checked on what the compiler reads: every crate of the workspace
//! (libraries, binaries, tests, benches) parsed by syn and its names resolved through
//! re-exports and globs. No import circle between the modules of one folder, no source file
//! over 500 lines, no function over 80 lines, no file the crates never read, the engine crate
//! free of the server's dependencies, and every path ARCHITECTURE.md names present. The
//! mutation tests at the end hold the checker itself to the cases it once missed.

mod code_map;
mod imports;
mod lengths;
mod requests;
mod tree;

use std::collections::BTreeSet;
use std::path::PathBuf;

use tree::{crate_roots, read_sources, repo, source_paths, Crate, Files};

const MAX_FILE_LINES: usize = 500;
const MAX_FUNCTION_LINES: usize = 80;

/// Every crate of the workspace, read from `files`.
fn crates(files: &Files) -> Vec<Crate> {
    crate_roots(files).iter().map(|root| Crate::load(files, root).unwrap_or_else(|e| panic!("{}", e.0))).collect()
}

fn circles_in(files: &Files) -> Vec<String> {
    crates(files).iter().flat_map(imports::crate_circles).collect()
}

#[test]
fn no_folder_has_an_import_circle() {
    let files = read_sources();
    let found = circles_in(&files);
    assert!(found.is_empty(), "import circles:\n{}", found.join("\n"));
    // The checker reads real code: the store's job queries use its writes.
    let krate = Crate::load(&files, &PathBuf::from("src/lib.rs")).unwrap();
    let graphs = imports::folder_graphs(&krate);
    assert!(graphs[&vec!["store".to_string()]]["jobs"].contains("writes"));
    // ... and sees through globs: the charts reach their style by `use super::*` alone.
    assert!(graphs[&vec!["charts".to_string()]]["rates"].contains("style"));
}

#[test]
fn every_rust_file_is_read_by_a_crate() {
    let files = read_sources();
    let read: BTreeSet<PathBuf> = crates(&files).iter().flat_map(Crate::files).collect();
    let unread: Vec<&PathBuf> = files.keys().filter(|f| !read.contains(*f)).collect();
    assert!(unread.is_empty(), "files no crate reads (a `mod` declaration is missing): {unread:?}");
    assert!(read.len() > 150, "read {} files", read.len());
}

#[test]
fn no_source_file_is_over_500_lines() {
    let mut paths = source_paths("rs");
    // The Python package's modules and tests, and the tests' Python scripts, keep the same rule.
    paths.extend(source_paths("py"));
    for expected in ["python/pegq/envs.py", "tests/pages/main.rs", "tests/common/mod.rs", "benches/engine.rs"] {
        assert!(paths.iter().any(|p| p.ends_with(expected)) || !repo().join(expected).exists(), "{expected} is read");
    }
    let long: Vec<String> = paths
        .iter()
        .map(|f| (f, std::fs::read_to_string(repo().join(f)).unwrap().lines().count()))
        .filter(|(_, n)| *n > MAX_FILE_LINES)
        .map(|(f, n)| format!("{} ({n} lines)", f.display()))
        .collect();
    assert!(long.is_empty(), "files over {MAX_FILE_LINES} lines: {long:?}");
}

/// The functions of `files` over the limit, test code left out: a `#[test]`, a `#[cfg(test)]`
/// item, and the integration tests below `tests/`.
fn long_functions(files: &Files) -> Vec<String> {
    let mut long = Vec::new();
    for (path, text) in files.iter().filter(|(p, _)| !p.starts_with("tests")) {
        let found = lengths::functions(text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        for f in found.into_iter().filter(|f| f.lines > MAX_FUNCTION_LINES && !f.test) {
            long.push(format!("{}:{}: {} ({} lines)", path.display(), f.line, f.name, f.lines));
        }
    }
    long
}

#[test]
fn no_function_is_over_80_lines() {
    let files = read_sources();
    let long = long_functions(&files);
    assert!(long.is_empty(), "functions over {MAX_FUNCTION_LINES} lines:\n{}", long.join("\n"));
}

/// `files` with `line` added at the end of `path`.
fn with_line(files: &Files, path: &str, line: &str) -> Files {
    let mut changed = files.clone();
    let text = changed.get_mut(&PathBuf::from(path)).unwrap_or_else(|| panic!("{path} is read"));
    text.push_str(line);
    changed
}

#[test]
fn a_circle_through_a_reexport_is_seen() {
    // store/writes.rs naming `super::JobFilter`, which store/mod.rs re-exports from store/jobs.rs,
    // closes a circle with jobs (which uses writes): resolved to jobs, not to the parent.
    let files = read_sources();
    let found = circles_in(&with_line(&files, "src/store/writes.rs", "\nuse super::JobFilter;\n"));
    assert!(found.iter().any(|c| c.contains("store: ") && c.contains("jobs") && c.contains("writes")), "{found:?}");
    // The two circles this checker found when it replaced a text scan, put back: the replay's
    // size named through the training module's re-export of the learner's constant, and a
    // cell's evaluation named through the study's re-export of the results.
    let engine = with_line(&files, "engine/src/training/options.rs", "\nconst B: usize = super::TRANSITION_BYTES;\n");
    let found = circles_in(&engine);
    assert!(found.iter().any(|c| c.contains("training: ") && c.contains("learner <-> options")), "{found:?}");
    let study = with_line(&files, "src/domain/study/seeds.rs", "\nuse super::FinishedCell;\n");
    let found = circles_in(&study);
    assert!(found.iter().any(|c| c.contains("study: ") && c.contains("results <-> seeds")), "{found:?}");
}

/// A crate of the given files, all under `src/`.
fn synthetic(files: &[(&str, &str)]) -> Files {
    files.iter().map(|(p, t)| (PathBuf::from(format!("src/{p}")), t.to_string())).collect()
}

#[test]
fn circles_through_reexports_globs_and_macro_arguments_are_seen() {
    let reexport = synthetic(&[
        ("lib.rs", "mod a;"),
        ("a/mod.rs", "mod x; mod y; pub use y::T;"),
        ("a/x.rs", "pub fn f() -> super::T { todo!() }"),
        ("a/y.rs", "pub struct T; fn g() { super::x::f(); }"),
    ]);
    assert_eq!(circles_in(&reexport), ["src/lib.rs: a: x <-> y"]);
    // A glob of the parent, whose private glob of a sibling brings the name in.
    let glob = synthetic(&[
        ("lib.rs", "mod charts; "),
        ("charts/mod.rs", "mod rates; mod style; use style::*;"),
        ("charts/rates.rs", "use super::*; pub fn draw() -> Colour { Colour }"),
        ("charts/style.rs", "pub struct Colour; fn f() { super::rates::draw(); }"),
    ]);
    assert_eq!(circles_in(&glob), ["src/lib.rs: charts: rates <-> style"]);
    // A path inside a macro's arguments, and a test module that may reach anywhere.
    let in_macro = synthetic(&[
        ("lib.rs", "mod a;"),
        ("a/mod.rs", "mod x; mod y;"),
        ("a/x.rs", "fn f() { println!(\"{}\", crate::a::y::N); }"),
        ("a/y.rs", "pub const N: u8 = 1;\n#[cfg(test)]\nmod tests { use crate::a::x::f; }"),
    ]);
    assert!(circles_in(&in_macro).is_empty());
    let both = with_line(&in_macro, "src/a/y.rs", "\nfn g() { assert!(crate::a::x::f == crate::a::x::f); }");
    assert_eq!(circles_in(&both), ["src/lib.rs: a: x <-> y"]);
}

#[test]
fn function_lengths_are_not_blinded_by_braces_in_literals() {
    let body = "    step();\n".repeat(88);
    // A char literal '}' once ended the count early ...
    let char_brace = format!("fn long() {{\n    let c = '}}';\n{body}}}\n");
    let found = lengths::functions(&char_brace).unwrap();
    assert_eq!(found, [lengths::Function { name: "long".into(), line: 1, lines: 91, test: false }]);
    // ... and a test string "{" hid every later function of the file.
    let test_string = format!("#[cfg(test)]\nconst S: &str = \"{{\";\nfn short() {{}}\nfn long() {{\n{body}}}\n");
    let found = long_functions(&synthetic(&[("lib.rs", &test_string)]));
    assert_eq!(found, ["src/lib.rs:4: long (90 lines)"]);
    // Methods, default trait methods and nested functions count too.
    let nested = format!("impl A {{ fn m(&self) {{ fn inner() {{\n{body}}} }} }}\ntrait T {{ fn d() {{\n{body}}} }}");
    let names: Vec<(String, usize)> =
        lengths::functions(&nested).unwrap().into_iter().map(|f| (f.name, f.lines)).collect();
    assert_eq!(names, [("m".to_string(), 90), ("inner".to_string(), 90), ("d".to_string(), 90)]);
}

#[test]
fn every_test_request_goes_through_the_contract_check() {
    let files = read_sources();
    let unchecked = requests::unchecked_requests(&files);
    assert!(
        unchecked.is_empty(),
        "requests sent around the contract check (send them with common::exchange, or list them in {} with why):\n{}",
        requests::RAW_LIST,
        unchecked.join("\n")
    );
    // Every listed function exists and sends a request of its own: the list holds no stale row.
    for (file, function) in requests::raw_transport(&files) {
        let text = files.get(&PathBuf::from(&file)).unwrap_or_else(|| panic!("{file} is listed but not read"));
        let sends = requests::senders(text);
        assert!(sends.iter().any(|(f, _)| *f == function), "{file}: {function} is listed but sends nothing raw");
    }
}

#[test]
fn the_request_check_sees_a_raw_send_and_not_a_channels() {
    let found = requests::senders(
        "fn t() {\n    let r = c.get(u).send();\n    tx.send(1);\n    assert!(c.get(v).send() == x);\n}",
    );
    assert_eq!(found, [("t".to_string(), 2), ("t".to_string(), 4)]);
}

#[test]
fn the_engine_crate_names_none_of_the_servers_dependencies() {
    code_map::builds_on("engine/Cargo.toml", &["clarabel", "rayon"]);
}

#[test]
fn the_python_package_builds_on_the_engine_alone() {
    code_map::builds_on("python/Cargo.toml", &["pegq-engine", "pyo3"]);
}

#[test]
fn every_path_the_code_map_names_exists() {
    code_map::every_named_path_exists();
}
