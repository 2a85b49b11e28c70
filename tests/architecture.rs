//! The shape of the code, checked from its text: no import circle between the modules of one
//! folder, no source file over 500 lines, no function over 80 lines but the listed tables, the
//! engine crate free of the server's dependencies, and every path ARCHITECTURE.md names present.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The crates' source roots, each read as one module tree.
const ROOTS: [&str; 3] = ["src", "engine/src", "python/src"];

const MAX_FILE_LINES: usize = 500;
const MAX_FUNCTION_LINES: usize = 80;

/// Functions allowed past [`MAX_FUNCTION_LINES`]: tables, whose length is their rows.
const TABLES: [&str; 0] = [];

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    files_ending(dir, "rs", out);
}

/// Every file below `dir` with the extension `ext`.
fn files_ending(dir: &Path, ext: &str, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let path = entry.unwrap().path();
        if path.is_dir() {
            files_ending(&path, ext, out);
        } else if path.extension().is_some_and(|e| e == ext) {
            out.push(path);
        }
    }
}

/// The module path of a file under its crate root: `store/jobs.rs` -> [store, jobs].
fn module_of(root: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(root).unwrap().with_extension("");
    let mut parts: Vec<String> = rel.iter().map(|p| p.to_string_lossy().into_owned()).collect();
    if matches!(parts.last().map(String::as_str), Some("mod" | "lib" | "main")) {
        parts.pop();
    }
    parts
}

/// The text with comments, string literals and `#[cfg(test)]` items removed (tests may reach
/// anywhere), so that only the code's own paths remain.
fn code_only(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let bytes = text.as_bytes();
    let mut i = 0;
    while i < bytes.len() {
        if text[i..].starts_with("//") {
            while i < bytes.len() && bytes[i] != b'\n' {
                i += 1;
            }
        } else if text[i..].starts_with("/*") {
            i += text[i..].find("*/").map_or(bytes.len() - i, |e| e + 2);
        } else if bytes[i] == b'"' && !text[..i].ends_with('\'') {
            i += 1;
            while i < bytes.len() && bytes[i] != b'"' {
                i += if bytes[i] == b'\\' { 2 } else { 1 };
            }
            i += 1;
            out.push_str("\"\"");
        } else if text[i..].starts_with("#[cfg(test)]") {
            // Skip the attribute and the item it guards: up to its `;` or its balanced braces.
            i += "#[cfg(test)]".len();
            let mut depth = 0usize;
            while i < bytes.len() {
                match bytes[i] {
                    b'{' => depth += 1,
                    b'}' => {
                        depth -= 1;
                        if depth == 0 {
                            i += 1;
                            break;
                        }
                    }
                    b';' if depth == 0 => {
                        i += 1;
                        break;
                    }
                    _ => {}
                }
                i += 1;
            }
        } else {
            let c = text[i..].chars().next().unwrap();
            out.push(c);
            i += c.len_utf8();
        }
    }
    out
}

/// Every `crate::` or `super::` path in `code`, braces expanded: `super::{a, b::c}` gives
/// `super::a` and `super::b::c`.
fn paths(code: &str) -> Vec<Vec<String>> {
    let mut found = Vec::new();
    let bytes = code.as_bytes();
    for start in 0..bytes.len() {
        let rest = &code[start..];
        let word_start = start == 0 || !(bytes[start - 1].is_ascii_alphanumeric() || bytes[start - 1] == b'_');
        if word_start && (rest.starts_with("crate::") || rest.starts_with("super::")) {
            expand(rest, &[], &mut found);
        }
    }
    found
}

/// Read one path from the start of `text` onto `prefix`, expanding a brace group.
fn expand(text: &str, prefix: &[String], out: &mut Vec<Vec<String>>) {
    let mut path = prefix.to_vec();
    let mut rest = text.trim_start();
    loop {
        if let Some(group) = rest.strip_prefix('{') {
            let mut depth = 0usize;
            let mut item_start = 0;
            for (k, c) in group.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => {
                        expand(&group[item_start..k], &path, out);
                        return;
                    }
                    '}' => depth -= 1,
                    ',' if depth == 0 => {
                        expand(&group[item_start..k], &path, out);
                        item_start = k + 1;
                    }
                    _ => {}
                }
            }
            return;
        }
        let end = rest.find(|c: char| !(c.is_alphanumeric() || c == '_')).unwrap_or(rest.len());
        if end == 0 {
            break;
        }
        path.push(rest[..end].to_string());
        rest = &rest[end..];
        match rest.strip_prefix("::") {
            Some(after) => rest = after,
            None => break,
        }
    }
    if !path.is_empty() {
        out.push(path);
    }
}

/// Resolve a path written in module `from` to an absolute module path.
fn resolve(from: &[String], path: &[String]) -> Vec<String> {
    let mut base: Vec<String> = Vec::new();
    let mut rest = path;
    if rest.first().is_some_and(|p| p == "super") {
        // `super` of module a::b is a, whether b is `a/b.rs` or `a/b/mod.rs`.
        base = from.to_vec();
        base.pop();
        rest = &rest[1..];
        while rest.first().is_some_and(|p| p == "super") {
            base.pop();
            rest = &rest[1..];
        }
    } else if rest.first().is_some_and(|p| p == "crate") {
        rest = &rest[1..];
    }
    base.extend(rest.iter().cloned());
    base
}

/// Every (module, the absolute paths its code names), per crate root.
fn module_paths(root: &str) -> BTreeMap<Vec<String>, Vec<Vec<String>>> {
    let root = repo().join(root);
    let mut files = Vec::new();
    rust_files(&root, &mut files);
    let mut modules = BTreeMap::new();
    for file in files {
        if file.file_name().is_some_and(|n| n == "tests.rs") {
            continue;
        }
        let module = module_of(&root, &file);
        let code = code_only(&std::fs::read_to_string(&file).unwrap());
        let named = paths(&code).iter().map(|p| resolve(&module, p)).collect();
        modules.insert(module, named);
    }
    modules
}

/// The strongly connected components of more than one node (Tarjan).
fn circles(graph: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    struct State<'a> {
        graph: &'a BTreeMap<String, BTreeSet<String>>,
        index: BTreeMap<&'a str, usize>,
        low: BTreeMap<&'a str, usize>,
        stack: Vec<&'a str>,
        found: Vec<Vec<String>>,
    }
    fn visit<'a>(s: &mut State<'a>, v: &'a str) {
        let i = s.index.len();
        s.index.insert(v, i);
        s.low.insert(v, i);
        s.stack.push(v);
        for w in &s.graph[v] {
            if !s.index.contains_key(w.as_str()) {
                visit(s, w);
                let lw = s.low[w.as_str()];
                let lv = s.low.get_mut(v).unwrap();
                *lv = (*lv).min(lw);
            } else if s.stack.contains(&w.as_str()) {
                let iw = s.index[w.as_str()];
                let lv = s.low.get_mut(v).unwrap();
                *lv = (*lv).min(iw);
            }
        }
        if s.low[v] == s.index[v] {
            let mut component = Vec::new();
            loop {
                let w = s.stack.pop().unwrap();
                component.push(w.to_string());
                if w == v {
                    break;
                }
            }
            if component.len() > 1 {
                component.sort();
                s.found.push(component);
            }
        }
    }
    let mut s = State { graph, index: BTreeMap::new(), low: BTreeMap::new(), stack: Vec::new(), found: Vec::new() };
    for v in graph.keys() {
        if !s.index.contains_key(v.as_str()) {
            visit(&mut s, v);
        }
    }
    s.found
}

/// For every folder, the import graph between its direct children, and its circles.
fn folder_circles(root: &str) -> Vec<String> {
    let modules = module_paths(root);
    let folders: BTreeSet<Vec<String>> =
        modules.keys().filter(|m| !m.is_empty()).map(|m| m[..m.len() - 1].to_vec()).collect();
    let mut found = Vec::new();
    for folder in folders {
        let child =
            |m: &[String]| (m.len() > folder.len() && m[..folder.len()] == folder[..]).then(|| m[folder.len()].clone());
        let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
        for module in modules.keys() {
            if let Some(c) = child(module) {
                graph.entry(c).or_default();
            }
        }
        for (module, named) in &modules {
            let Some(from) = child(module) else { continue };
            for path in named {
                if let Some(to) = child(path) {
                    if to != from && graph.contains_key(&to) {
                        graph.get_mut(&from).unwrap().insert(to);
                    }
                }
            }
        }
        for circle in circles(&graph) {
            found.push(format!("{root}/{}: {}", folder.join("/"), circle.join(" <-> ")));
        }
    }
    found
}

#[test]
fn the_circle_finder_sees_a_circle_through_a_brace_group() {
    let named = paths(&code_only("use super::{a, b::{c, d}};\nfn f() { crate::x::y(); } // crate::z\n"));
    let names: Vec<String> = named.iter().map(|p| p.join("::")).collect();
    assert_eq!(names, ["super::a", "super::b::c", "super::b::d", "crate::x::y"]);
    let graph: BTreeMap<String, BTreeSet<String>> = [
        ("a".to_string(), BTreeSet::from(["b".to_string()])),
        ("b".to_string(), BTreeSet::from(["c".to_string()])),
        ("c".to_string(), BTreeSet::from(["a".to_string()])),
        ("d".to_string(), BTreeSet::from(["a".to_string()])),
    ]
    .into();
    assert_eq!(circles(&graph), vec![vec!["a".to_string(), "b".to_string(), "c".to_string()]]);
    assert_eq!(resolve(&["store".into(), "jobs".into()], &["super".into(), "db".into()]), ["store", "db"]);
    assert_eq!(code_only("#[cfg(test)]\nmod tests { use super::x; }\nuse super::y;"), "\nuse super::y;");
}

#[test]
fn no_folder_has_an_import_circle() {
    let found: Vec<String> = ROOTS.iter().flat_map(|root| folder_circles(root)).collect();
    assert!(found.is_empty(), "import circles:\n{}", found.join("\n"));
    // The finder reads real code: the store's files do name each other.
    let store = module_paths("src");
    let jobs = &store[&vec!["store".to_string(), "jobs".to_string()]];
    assert!(jobs.iter().any(|p| p.starts_with(&["store".to_string(), "writes".to_string()])));
}

#[test]
fn no_source_file_is_over_500_lines() {
    let mut files = Vec::new();
    for root in ROOTS {
        rust_files(&repo().join(root), &mut files);
    }
    // The Python package's own modules and tests keep the same rule.
    files_ending(&repo().join("python"), "py", &mut files);
    assert!(files.iter().any(|f| f.ends_with("python/pegq/envs.py")), "the Python modules are read");
    assert!(files.len() > 50, "read {} files", files.len());
    let long: Vec<String> = files
        .iter()
        .map(|f| (f, std::fs::read_to_string(f).unwrap().lines().count()))
        .filter(|(_, n)| *n > MAX_FILE_LINES)
        .map(|(f, n)| format!("{} ({n} lines)", f.strip_prefix(repo()).unwrap().display()))
        .collect();
    assert!(long.is_empty(), "files over {MAX_FILE_LINES} lines: {long:?}");
}

/// Every `fn` of the code (tests left out) with its length in lines, found by its braces.
fn functions(code: &str) -> Vec<(String, usize)> {
    let lines: Vec<&str> = code.lines().collect();
    let mut found = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let trimmed = line.trim_start();
        let Some(at) = trimmed.find("fn ") else { continue };
        let head = &trimmed[..at];
        let is_item = head
            .split_whitespace()
            .all(|w| matches!(w, "pub" | "async" | "const" | "unsafe" | "extern" | "default") || w.starts_with("pub("));
        if !is_item {
            continue;
        }
        let name: String = trimmed[at + 3..].chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
        // From the signature's line to the brace that closes the body.
        let mut depth = 0i64;
        let mut opened = false;
        'body: for (j, l) in lines.iter().enumerate().skip(i) {
            for c in l.chars() {
                match c {
                    '{' => {
                        depth += 1;
                        opened = true;
                    }
                    '}' => depth -= 1,
                    ';' if !opened && depth == 0 => break 'body,
                    _ => {}
                }
                if opened && depth == 0 {
                    found.push((name.clone(), j - i + 1));
                    break 'body;
                }
            }
        }
    }
    found
}

#[test]
fn no_function_is_over_80_lines_but_the_tables() {
    assert_eq!(functions("fn a() {\n    b();\n}\npub(crate) async fn c(x: u8);\n"), [("a".to_string(), 3)]);
    let mut files = Vec::new();
    for root in ROOTS {
        rust_files(&repo().join(root), &mut files);
    }
    let mut long = Vec::new();
    for file in files.iter().filter(|f| f.file_name().is_none_or(|n| n != "tests.rs")) {
        let code = code_only(&std::fs::read_to_string(file).unwrap());
        for (name, n) in functions(&code) {
            if n > MAX_FUNCTION_LINES && !TABLES.contains(&name.as_str()) {
                long.push(format!("{}: {name} ({n} lines)", file.strip_prefix(repo()).unwrap().display()));
            }
        }
    }
    assert!(long.is_empty(), "functions over {MAX_FUNCTION_LINES} lines:\n{}", long.join("\n"));
}

/// The crates a manifest's `[dependencies]` table names.
fn dependencies_of(manifest: &str) -> Vec<String> {
    let manifest = std::fs::read_to_string(repo().join(manifest)).unwrap();
    manifest
        .split("[dependencies]")
        .nth(1)
        .expect("the manifest has [dependencies]")
        .lines()
        .take_while(|l| !l.starts_with('['))
        .filter_map(|l| l.split(['.', ' ', '=']).next().filter(|name| !name.is_empty() && !name.starts_with('#')))
        .map(String::from)
        .collect()
}

const SERVER_SIDE: [&str; 8] = ["axum", "tokio", "sqlx", "tower-http", "plotters", "askama", "tracing", "pegq"];

/// `manifest` names every crate of `needs` and none of the server's.
fn builds_on(manifest: &str, needs: &[&str]) {
    let dependencies = dependencies_of(manifest);
    for needed in needs {
        assert!(dependencies.iter().any(|d| d == needed), "{manifest} lacks {needed}: {dependencies:?}");
    }
    for server_side in SERVER_SIDE {
        assert!(!dependencies.iter().any(|d| d == server_side), "{manifest} depends on {server_side}");
    }
}

#[test]
fn the_engine_crate_names_none_of_the_servers_dependencies() {
    builds_on("engine/Cargo.toml", &["clarabel", "rayon"]);
}

#[test]
fn the_python_package_builds_on_the_engine_alone() {
    builds_on("python/Cargo.toml", &["pegq-engine", "pyo3"]);
}

/// The paths a line of the code map names: `a/{b,c}.rs` expands to `a/b.rs`, `a/c.rs`.
fn expand_braces(path: &str) -> Vec<String> {
    match (path.find('{'), path.find('}')) {
        (Some(open), Some(close)) if open < close => path[open + 1..close]
            .split(',')
            .flat_map(|alt| expand_braces(&format!("{}{}{}", &path[..open], alt.trim(), &path[close + 1..])))
            .collect(),
        _ => vec![path.to_string()],
    }
}

/// Whether a file or folder named `name` lies anywhere below `dir`.
fn found_below(dir: &Path, name: &str) -> bool {
    let Ok(entries) = std::fs::read_dir(dir) else { return false };
    entries.flatten().any(|e| {
        let path = e.path();
        e.file_name() == name.trim_end_matches('/') || (path.is_dir() && found_below(&path, name))
    })
}

#[test]
fn every_path_the_code_map_names_exists() {
    let map = std::fs::read_to_string(repo().join("ARCHITECTURE.md")).unwrap();
    let mut folder = String::new();
    let mut checked = 0;
    let mut missing = Vec::new();
    for line in map.lines() {
        if line.starts_with("### ") {
            // A section names its folder first: "### `src/store/` — ...".
            folder = line.split('`').skip(1).step_by(2).find(|f| f.ends_with('/')).unwrap_or("").to_string();
        }
        // A table row may name its folder first (`charts/`), then files in it.
        let mut row_folder = String::new();
        for (k, token) in line.split('`').enumerate() {
            let looks_like_path = k % 2 == 1
                && !token.contains([' ', '<', '*'])
                && (token.ends_with(".rs")
                    || token.ends_with('/')
                    || token.ends_with(".md")
                    || token.ends_with(".yaml"));
            if !looks_like_path {
                continue;
            }
            for path in expand_braces(token) {
                let base = repo().join(&folder);
                let candidates = [base.join(&path), base.join(&row_folder).join(&path), repo().join(&path)];
                checked += 1;
                // A bare file name (`mod.rs`, `tests.rs`) may stand for any such file below.
                let bare = !path.trim_end_matches('/').contains('/');
                let found = candidates.iter().any(|c| c.exists()) || (bare && found_below(&base, &path));
                if !found {
                    missing.push(format!("{path} (in {})", if folder.is_empty() { "the top" } else { &folder }));
                }
            }
            if line.starts_with('|') && row_folder.is_empty() && token.ends_with('/') {
                row_folder = token.to_string();
            }
        }
    }
    assert!(checked > 40, "only {checked} paths read from ARCHITECTURE.md");
    assert!(missing.is_empty(), "ARCHITECTURE.md names paths that do not exist: {missing:?}");
}
