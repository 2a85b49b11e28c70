//! The workspace's crates read as module trees by a real Rust parser (syn): each module's
//! definitions, imports and the paths its code names, with `#[cfg(test)]` code set apart.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use syn::visit::Visit;

/// Source files by their path relative to the repository, read once so that a test can change
/// one in memory and read the tree again.
pub type Files = BTreeMap<PathBuf, String>;

/// The folders whose files the rules cover, and the one file at the top.
pub const SOURCE_DIRS: [&str; 5] = ["src", "engine", "python", "tests", "benches"];
pub const TOP_FILES: [&str; 1] = ["build.rs"];

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every file of the repository's sources ending in `.ext` (build output and virtual
/// environments left out), by its path relative to the repository.
pub fn source_paths(ext: &str) -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = TOP_FILES.iter().map(PathBuf::from).filter(|p| repo().join(p).exists()).collect();
    for dir in SOURCE_DIRS {
        walk(&repo(), Path::new(dir), ext, &mut out);
    }
    out.retain(|p| p.extension().is_some_and(|e| e == ext));
    out
}

fn walk(repo: &Path, dir: &Path, ext: &str, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(repo.join(dir)) else { return };
    let mut entries: Vec<_> = entries.flatten().collect();
    entries.sort_by_key(|e| e.file_name());
    for entry in entries {
        let name = entry.file_name().to_string_lossy().into_owned();
        let rel = dir.join(&name);
        if entry.path().is_dir() {
            if !(name.starts_with('.') || name == "target" || name == "__pycache__") {
                walk(repo, &rel, ext, out);
            }
        } else if name.ends_with(&format!(".{ext}")) {
            out.push(rel);
        }
    }
}

/// Every Rust source file of the repository, read.
pub fn read_sources() -> Files {
    source_paths("rs").into_iter().map(|p| (p.clone(), std::fs::read_to_string(repo().join(&p)).unwrap())).collect()
}

/// The files that start a crate: libraries, binaries, each integration test and bench, build
/// scripts, and the helper packages below `benches/`.
pub fn crate_roots(files: &Files) -> Vec<PathBuf> {
    let mut roots = Vec::new();
    for path in files.keys() {
        let parts: Vec<String> = path.iter().map(|p| p.to_string_lossy().into_owned()).collect();
        let parts: Vec<&str> = parts.iter().map(String::as_str).collect();
        let is_root = matches!(
            parts.as_slice(),
            ["build.rs"]
                | [.., "src", "lib.rs" | "main.rs"]
                | ["tests" | "benches", _]
                | ["engine", "tests" | "benches", _]
                | ["tests" | "benches", _, "main.rs"]
        );
        if is_root {
            roots.push(path.clone());
        }
    }
    roots
}

/// One `use` leaf: the name it brings into scope and the path it was written with.
#[derive(Debug, Clone)]
pub struct Import {
    pub name: String,
    pub path: Vec<String>,
}

/// One module of a crate.
#[derive(Debug, Default)]
pub struct Module {
    pub file: PathBuf,
    /// Inside `#[cfg(test)]`: tests may reach anywhere.
    pub test_only: bool,
    /// The names defined here, each with the module that defines it (a `#[macro_export]`
    /// macro is named at the crate's root but defined where it is written).
    pub items: BTreeMap<String, Vec<String>>,
    pub children: BTreeSet<String>,
    pub imports: Vec<Import>,
    pub globs: Vec<Vec<String>>,
    /// The paths the module's code names, as written (imports inside functions among them).
    pub named: Vec<Vec<String>>,
}

/// A crate: its modules by module path (the root is the empty path).
#[derive(Debug, Default)]
pub struct Crate {
    pub root: PathBuf,
    pub modules: BTreeMap<Vec<String>, Module>,
}

#[derive(Debug)]
pub struct TreeError(pub String);

impl Crate {
    /// Read the crate that starts at `root`, following its `mod` declarations through `files`.
    pub fn load(files: &Files, root: &Path) -> Result<Crate, TreeError> {
        let mut krate = Crate { root: root.to_path_buf(), modules: BTreeMap::new() };
        let dir = root.parent().unwrap_or(Path::new("")).to_path_buf();
        krate.load_file(files, root, Vec::new(), dir, false)?;
        Ok(krate)
    }

    /// Every file the crate reads.
    pub fn files(&self) -> BTreeSet<PathBuf> {
        self.modules.values().map(|m| m.file.clone()).collect()
    }

    fn load_file(
        &mut self,
        files: &Files,
        file: &Path,
        module: Vec<String>,
        child_dir: PathBuf,
        test_only: bool,
    ) -> Result<(), TreeError> {
        let text = files.get(file).ok_or_else(|| TreeError(format!("{} is not read", file.display())))?;
        let parsed = syn::parse_file(text).map_err(|e| TreeError(format!("{}: {e}", file.display())))?;
        let context = Context { file: file.to_path_buf(), child_dir, test_only };
        self.load_items(files, &parsed.items, module, &context)
    }

    fn load_items(
        &mut self,
        files: &Files,
        items: &[syn::Item],
        module: Vec<String>,
        context: &Context,
    ) -> Result<(), TreeError> {
        let mut this = Module { file: context.file.clone(), test_only: context.test_only, ..Module::default() };
        let mut submodules = Vec::new();
        for item in items {
            let test_item = context.test_only || is_test_only(item_attrs(item));
            match item {
                syn::Item::Mod(m) => {
                    let name = m.ident.to_string();
                    this.items.insert(name.clone(), [module.clone(), vec![name.clone()]].concat());
                    this.children.insert(name);
                    submodules.push((m, test_item));
                }
                syn::Item::Use(u) if !test_item || context.test_only => {
                    use_leaves(&u.tree, &mut Vec::new(), &mut this.imports, &mut this.globs);
                }
                syn::Item::Macro(m) if m.ident.is_some() => {
                    let name = m.ident.as_ref().unwrap().to_string();
                    let exported = m.attrs.iter().any(|a| a.path().is_ident("macro_export"));
                    if exported {
                        self.modules.entry(Vec::new()).or_default().items.insert(name, module.clone());
                    } else {
                        this.items.insert(name, module.clone());
                    }
                    if !test_item || context.test_only {
                        macro_paths(m.mac.tokens.clone(), &mut this.named);
                    }
                }
                _ => {
                    for name in item_name(item).into_iter().chain(macro_item_names(item)) {
                        this.items.insert(name, module.clone());
                    }
                    if !test_item || context.test_only {
                        let mut collector = PathCollector { named: &mut this.named, keep_tests: context.test_only };
                        collector.visit_item(item);
                    }
                }
            }
        }
        // A macro_export seen earlier may already have made the root's entry.
        let entry = self.modules.entry(module.clone()).or_default();
        this.items.extend(std::mem::take(&mut entry.items));
        *entry = this;
        for (m, test_item) in submodules {
            self.load_submodule(files, m, &module, context, test_item)?;
        }
        Ok(())
    }

    fn load_submodule(
        &mut self,
        files: &Files,
        m: &syn::ItemMod,
        parent: &[String],
        context: &Context,
        test_only: bool,
    ) -> Result<(), TreeError> {
        let name = m.ident.to_string();
        let module = [parent.to_vec(), vec![name.clone()]].concat();
        if let Some((_, items)) = &m.content {
            let inner = Context { child_dir: context.child_dir.join(&name), test_only, ..context.clone() };
            return self.load_items(files, items, module, &inner);
        }
        let explicit = m.attrs.iter().find_map(path_attribute);
        let (file, child_dir) = match explicit {
            Some(p) => {
                let file = normalized(&context.file.parent().unwrap_or(Path::new("")).join(p));
                // A `mod.rs` keeps its children beside it, wherever it was loaded from.
                let dir = if file.ends_with("mod.rs") {
                    file.parent().unwrap().to_path_buf()
                } else {
                    file.with_extension("")
                };
                (file, dir)
            }
            None => {
                let flat = context.child_dir.join(format!("{name}.rs"));
                if files.contains_key(&flat) {
                    (flat, context.child_dir.join(&name))
                } else {
                    (context.child_dir.join(&name).join("mod.rs"), context.child_dir.join(&name))
                }
            }
        };
        self.load_file(files, &file, module, child_dir, test_only)
    }
}

#[derive(Clone)]
struct Context {
    file: PathBuf,
    /// Where the files of this module's `mod x;` declarations lie.
    child_dir: PathBuf,
    test_only: bool,
}

/// `a/b/../c.rs` as `a/c.rs`.
fn normalized(path: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for part in path.components() {
        match part {
            std::path::Component::ParentDir => {
                out.pop();
            }
            std::path::Component::CurDir => {}
            other => out.push(other),
        }
    }
    out
}

fn path_attribute(attr: &syn::Attribute) -> Option<String> {
    let syn::Meta::NameValue(nv) = &attr.meta else { return None };
    if !nv.path.is_ident("path") {
        return None;
    }
    match &nv.value {
        syn::Expr::Lit(syn::ExprLit { lit: syn::Lit::Str(s), .. }) => Some(s.value()),
        _ => None,
    }
}

/// `#[cfg(test)]`, or a `cfg` whose condition is only `test` joined by `all`.
pub fn is_test_only(attrs: &[syn::Attribute]) -> bool {
    attrs.iter().any(|a| {
        a.path().is_ident("cfg")
            && a.parse_args::<syn::Meta>().is_ok_and(|m| match &m {
                syn::Meta::Path(p) => p.is_ident("test"),
                syn::Meta::List(l) => {
                    l.path.is_ident("all") && l.tokens.to_string().split(',').any(|t| t.trim() == "test")
                }
                _ => false,
            })
    })
}

pub fn item_attrs(item: &syn::Item) -> &[syn::Attribute] {
    use syn::Item::*;
    match item {
        Const(i) => &i.attrs,
        Enum(i) => &i.attrs,
        ExternCrate(i) => &i.attrs,
        Fn(i) => &i.attrs,
        ForeignMod(i) => &i.attrs,
        Impl(i) => &i.attrs,
        Macro(i) => &i.attrs,
        Mod(i) => &i.attrs,
        Static(i) => &i.attrs,
        Struct(i) => &i.attrs,
        Trait(i) => &i.attrs,
        TraitAlias(i) => &i.attrs,
        Type(i) => &i.attrs,
        Union(i) => &i.attrs,
        Use(i) => &i.attrs,
        _ => &[],
    }
}

fn item_name(item: &syn::Item) -> Option<String> {
    use syn::Item::*;
    let ident = match item {
        Const(i) => &i.ident,
        Enum(i) => &i.ident,
        Fn(i) => &i.sig.ident,
        Static(i) => &i.ident,
        Struct(i) => &i.ident,
        Trait(i) => &i.ident,
        TraitAlias(i) => &i.ident,
        Type(i) => &i.ident,
        Union(i) => &i.ident,
        _ => return None,
    };
    Some(ident.to_string())
}

/// The leaves of a `use` tree: `use a::{b, c::d as e, f::*}` gives b = a::b, e = a::c::d and a
/// glob of a::f.
pub fn use_leaves(tree: &syn::UseTree, prefix: &mut Vec<String>, out: &mut Vec<Import>, globs: &mut Vec<Vec<String>>) {
    match tree {
        syn::UseTree::Path(p) => {
            prefix.push(p.ident.to_string());
            use_leaves(&p.tree, prefix, out, globs);
            prefix.pop();
        }
        syn::UseTree::Name(n) if n.ident == "self" => {
            if let Some(last) = prefix.last() {
                out.push(Import { name: last.clone(), path: prefix.clone() });
            }
        }
        syn::UseTree::Name(n) => {
            let name = n.ident.to_string();
            out.push(Import { name: name.clone(), path: [prefix.clone(), vec![name]].concat() });
        }
        syn::UseTree::Rename(r) => {
            let path = [prefix.clone(), vec![r.ident.to_string()]].concat();
            out.push(Import { name: r.rename.to_string(), path });
        }
        syn::UseTree::Glob(_) => globs.push(prefix.clone()),
        syn::UseTree::Group(g) => {
            for t in &g.items {
                use_leaves(t, prefix, out, globs);
            }
        }
    }
}

/// Every path in the code it visits, `#[cfg(test)]` items left out (unless the code is a
/// test's own); a macro's arguments are read as expressions where they parse as such, and
/// otherwise searched for `crate::`, `super::` and `self::` paths.
struct PathCollector<'a> {
    named: &'a mut Vec<Vec<String>>,
    keep_tests: bool,
}

impl<'ast> Visit<'ast> for PathCollector<'_> {
    fn visit_item(&mut self, item: &'ast syn::Item) {
        if self.keep_tests || !is_test_only(item_attrs(item)) {
            syn::visit::visit_item(self, item);
        }
    }

    fn visit_item_use(&mut self, u: &'ast syn::ItemUse) {
        let (mut imports, mut globs) = (Vec::new(), Vec::new());
        use_leaves(&u.tree, &mut Vec::new(), &mut imports, &mut globs);
        self.named.extend(imports.into_iter().map(|i| i.path).chain(globs));
    }

    fn visit_impl_item_fn(&mut self, f: &'ast syn::ImplItemFn) {
        if self.keep_tests || !is_test_only(&f.attrs) {
            syn::visit::visit_impl_item_fn(self, f);
        }
    }

    fn visit_path(&mut self, path: &'ast syn::Path) {
        if path.leading_colon.is_none() {
            self.named.push(path.segments.iter().map(|s| s.ident.to_string()).collect());
        }
        syn::visit::visit_path(self, path);
    }

    fn visit_macro(&mut self, mac: &'ast syn::Macro) {
        self.visit_path(&mac.path);
        let parser = syn::punctuated::Punctuated::<syn::Expr, syn::Token![,]>::parse_terminated;
        match syn::parse::Parser::parse2(parser, mac.tokens.clone()) {
            Ok(exprs) => exprs.iter().for_each(|e| self.visit_expr(e)),
            Err(_) => macro_paths(mac.tokens.clone(), self.named),
        }
    }
}

/// The `crate::`, `$crate::`, `super::` and `self::` paths in a token stream.
fn macro_paths(tokens: proc_macro2::TokenStream, out: &mut Vec<Vec<String>>) {
    use proc_macro2::TokenTree;
    let tokens: Vec<TokenTree> = tokens.into_iter().collect();
    let mut i = 0;
    while i < tokens.len() {
        if let TokenTree::Group(g) = &tokens[i] {
            macro_paths(g.stream(), out);
        }
        let starts =
            matches!(&tokens[i], TokenTree::Ident(id) if ["crate", "super", "self"].contains(&id.to_string().as_str()));
        if !starts {
            i += 1;
            continue;
        }
        let mut path = vec![tokens[i].to_string()];
        let mut j = i + 1;
        while j < tokens.len() && is_path_separator(&tokens[j..]) {
            match tokens.get(j + 2) {
                Some(TokenTree::Ident(id)) => path.push(id.to_string()),
                _ => break,
            }
            j += 3;
        }
        if path.len() > 1 {
            out.push(path);
        }
        i = j.max(i + 1);
    }
}

/// The items a macro invocation at item level declares, read off its tokens: the name after
/// each `struct`, `enum`, `fn`, `const`, `static`, `type` or `trait` (`named_enum! { pub enum
/// Outcome { .. } }` defines `Outcome`).
fn macro_item_names(item: &syn::Item) -> Vec<String> {
    let syn::Item::Macro(m) = item else { return Vec::new() };
    let mut names = Vec::new();
    let mut previous_was_keyword = false;
    for token in m.mac.tokens.clone() {
        if let proc_macro2::TokenTree::Ident(id) = &token {
            let word = id.to_string();
            if previous_was_keyword {
                names.push(word.clone());
            }
            previous_was_keyword =
                ["struct", "enum", "fn", "const", "static", "type", "trait"].contains(&word.as_str());
        } else {
            previous_was_keyword = false;
        }
    }
    names
}

fn is_path_separator(tokens: &[proc_macro2::TokenTree]) -> bool {
    use proc_macro2::{Spacing, TokenTree};
    matches!(tokens, [TokenTree::Punct(a), TokenTree::Punct(b), ..]
        if a.as_char() == ':' && a.spacing() == Spacing::Joint && b.as_char() == ':')
}
