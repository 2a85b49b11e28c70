//! Name resolution over a crate's module tree, as rustc does it for the paths that matter here:
//! `crate`, `super` and `self`, a module's own items, its imports, re-exports followed to the
//! module that defines the item, and glob imports. A path that names nothing of the crate
//! (another crate, the prelude, a local variable) resolves to nothing.

use std::collections::{BTreeMap, BTreeSet};

use crate::tree::{Crate, Module};

/// Resolution gives up past this many steps through imports: a longer chain is a circle of
/// re-exports, which rustc refuses anyway.
const MAX_DEPTH: usize = 24;

/// What a name resolves to.
#[derive(Debug, Clone, PartialEq)]
enum Found {
    Module(Vec<String>),
    /// An item, by the module that defines it.
    Item(Vec<String>),
}

pub struct Resolver<'a> {
    krate: &'a Crate,
    /// The (module, name) lookups under way: a glob that leads back to a module already being
    /// searched (a child's `use super::*` under a parent's glob of it) finds nothing new there.
    searching: std::cell::RefCell<Vec<(Vec<String>, String)>>,
}

impl<'a> Resolver<'a> {
    pub fn new(krate: &'a Crate) -> Self {
        Resolver { krate, searching: Default::default() }
    }

    /// The crate's modules a path written in module `from` passes through or ends in, the module
    /// that defines what it names last; empty when it names nothing of the crate.
    pub fn touched(&self, from: &[String], path: &[String]) -> Vec<Vec<String>> {
        let mut touched = Vec::new();
        self.resolve_path(from, path, &mut touched, 0);
        touched
    }

    fn resolve_path(
        &self,
        from: &[String],
        path: &[String],
        touched: &mut Vec<Vec<String>>,
        depth: usize,
    ) -> Option<Found> {
        let first = path.first()?.as_str();
        let (start, rest) = match first {
            "crate" => (Vec::new(), &path[1..]),
            "self" => (from.to_vec(), &path[1..]),
            "super" => {
                let mut base = from.to_vec();
                let mut rest = path;
                while rest.first().is_some_and(|p| p == "super") {
                    base.pop()?;
                    rest = &rest[1..];
                }
                (base, rest)
            }
            _ => (from.to_vec(), path),
        };
        self.walk(start, rest, touched, depth)
    }

    fn walk(
        &self,
        mut at: Vec<String>,
        segments: &[String],
        touched: &mut Vec<Vec<String>>,
        depth: usize,
    ) -> Option<Found> {
        if segments.is_empty() {
            touched.push(at.clone());
            return Some(Found::Module(at));
        }
        for (k, name) in segments.iter().enumerate() {
            match self.lookup(&at, name, touched, depth)? {
                Found::Module(m) => {
                    touched.push(m.clone());
                    if k + 1 == segments.len() {
                        return Some(Found::Module(m));
                    }
                    at = m;
                }
                Found::Item(defining) => {
                    // What follows an item (a variant, an associated item) is the item's.
                    touched.push(defining.clone());
                    return Some(Found::Item(defining));
                }
            }
        }
        None
    }

    /// A name in the scope of module `at`: its items, then its imports, then its globs.
    fn lookup(&self, at: &[String], name: &str, touched: &mut Vec<Vec<String>>, depth: usize) -> Option<Found> {
        if depth > MAX_DEPTH {
            return None;
        }
        let key = (at.to_vec(), name.to_string());
        if self.searching.borrow().contains(&key) {
            return None;
        }
        self.searching.borrow_mut().push(key);
        let found = self.lookup_here(at, name, touched, depth);
        self.searching.borrow_mut().pop();
        found
    }

    fn lookup_here(&self, at: &[String], name: &str, touched: &mut Vec<Vec<String>>, depth: usize) -> Option<Found> {
        let module = self.krate.modules.get(at)?;
        if module.children.contains(name) {
            return Some(Found::Module([at.to_vec(), vec![name.to_string()]].concat()));
        }
        if let Some(defining) = module.items.get(name) {
            return Some(Found::Item(defining.clone()));
        }
        if let Some(import) = module.imports.iter().find(|i| i.name == name) {
            return self.resolve_path(at, &import.path, touched, depth + 1);
        }
        for glob in &module.globs {
            let mut through = Vec::new();
            if let Some(Found::Module(source)) = self.resolve_path(at, glob, &mut through, depth + 1) {
                let mut inner = Vec::new();
                if let Some(found) = self.lookup(&source, name, &mut inner, depth + 1) {
                    touched.extend(through);
                    touched.extend(inner);
                    return Some(found);
                }
            }
        }
        None
    }

    /// Every module the code of `module` depends on: what its imports, globs and named paths
    /// pass through or end in.
    pub fn dependencies(&self, path: &[String], module: &Module) -> BTreeSet<Vec<String>> {
        let written = module.imports.iter().map(|i| &i.path).chain(&module.globs).chain(&module.named);
        written.flat_map(|p| self.touched(path, p)).collect()
    }
}

/// For every folder of the crate, the graph between its direct child modules (test modules
/// left out): an edge from a child to another when any module below the first depends on any
/// module below the second.
pub fn folder_graphs(krate: &Crate) -> BTreeMap<Vec<String>, BTreeMap<String, BTreeSet<String>>> {
    let resolver = Resolver::new(krate);
    let live: Vec<(&Vec<String>, &Module)> = krate.modules.iter().filter(|(_, m)| !m.test_only).collect();
    let dependencies: Vec<(&Vec<String>, BTreeSet<Vec<String>>)> =
        live.iter().map(|(path, m)| (*path, resolver.dependencies(path, m))).collect();
    let mut graphs: BTreeMap<Vec<String>, BTreeMap<String, BTreeSet<String>>> = BTreeMap::new();
    for (path, _) in &live {
        if let Some((name, folder)) = path.split_last() {
            graphs.entry(folder.to_vec()).or_default().entry(name.clone()).or_default();
        }
    }
    for (folder, graph) in graphs.iter_mut() {
        let child = |m: &[String]| (m.len() > folder.len() && m.starts_with(folder)).then(|| m[folder.len()].clone());
        for (from_path, depends_on) in &dependencies {
            let Some(from) = child(from_path) else { continue };
            for to in depends_on.iter().filter_map(|m| child(m)) {
                if to != from && graph.contains_key(&to) {
                    graph.get_mut(&from).unwrap().insert(to);
                }
            }
        }
    }
    graphs
}

/// The strongly connected components of more than one node (Tarjan), each sorted.
pub fn circles(graph: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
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

/// Every circle of the crate, as "folder: a <-> b".
pub fn crate_circles(krate: &Crate) -> Vec<String> {
    let mut found = Vec::new();
    for (folder, graph) in folder_graphs(krate) {
        for circle in circles(&graph) {
            let name = if folder.is_empty() { "(root)".to_string() } else { folder.join("::") };
            found.push(format!("{}: {name}: {}", krate.root.display(), circle.join(" <-> ")));
        }
    }
    found
}
