//! What the manifests and ARCHITECTURE.md promise: the engine and the Python package free of
//! the server's dependencies, and every path the code map names present.

use std::path::Path;

use crate::tree::repo;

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
pub fn builds_on(manifest: &str, needs: &[&str]) {
    let dependencies = dependencies_of(manifest);
    for needed in needs {
        assert!(dependencies.iter().any(|d| d == needed), "{manifest} lacks {needed}: {dependencies:?}");
    }
    for server_side in SERVER_SIDE {
        assert!(!dependencies.iter().any(|d| d == server_side), "{manifest} depends on {server_side}");
    }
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

/// Every file or folder ARCHITECTURE.md names exists.
pub fn every_named_path_exists() {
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
