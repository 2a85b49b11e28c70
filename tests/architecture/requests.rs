//! Every request a test sends goes through the contract check (`tests/common/exchange.rs`),
//! but those its `RAW_TRANSPORT` list names with a reason: found by the parser, as a call of
//! `.send()` with no argument (how reqwest sends; a channel's `send` takes its message).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use syn::visit::Visit;

use crate::tree::Files;

/// Where the list of raw requests lives.
pub const RAW_LIST: &str = "tests/common/exchange.rs";

/// The (file, function) pairs `RAW_TRANSPORT` names, each with a reason.
pub fn raw_transport(files: &Files) -> BTreeSet<(String, String)> {
    let text = &files[&PathBuf::from(RAW_LIST)];
    let file = syn::parse_file(text).expect("the raw list parses");
    let list = file
        .items
        .iter()
        .find_map(|item| match item {
            syn::Item::Const(c) if c.ident == "RAW_TRANSPORT" => Some(&c.expr),
            _ => None,
        })
        .expect("RAW_TRANSPORT is a const");
    let mut entries = BTreeSet::new();
    let syn::Expr::Reference(reference) = &**list else { panic!("RAW_TRANSPORT is &[...]") };
    let syn::Expr::Array(rows) = &*reference.expr else { panic!("RAW_TRANSPORT is &[...]") };
    for row in &rows.elems {
        let syn::Expr::Tuple(tuple) = row else { panic!("a row is (file, function, reason)") };
        let strings: Vec<String> = tuple
            .elems
            .iter()
            .map(|e| match e {
                syn::Expr::Lit(syn::ExprLit { lit: syn::Lit::Str(s), .. }) => s.value(),
                _ => panic!("a row holds string literals"),
            })
            .collect();
        assert!(strings.len() == 3 && !strings[2].trim().is_empty(), "a row gives its reason: {strings:?}");
        entries.insert((strings[0].clone(), strings[1].clone()));
    }
    entries
}

/// The functions of a file that send a request themselves: (function, line).
pub fn senders(text: &str) -> Vec<(String, usize)> {
    let file = syn::parse_file(text).expect("a test file parses");
    let mut finder = Senders { function: Vec::new(), found: Vec::new() };
    finder.visit_file(&file);
    finder.found
}

struct Senders {
    function: Vec<String>,
    found: Vec<(String, usize)>,
}

impl<'ast> Visit<'ast> for Senders {
    fn visit_item_fn(&mut self, f: &'ast syn::ItemFn) {
        self.function.push(f.sig.ident.to_string());
        syn::visit::visit_item_fn(self, f);
        self.function.pop();
    }

    fn visit_expr_method_call(&mut self, call: &'ast syn::ExprMethodCall) {
        if call.method == "send" && call.args.is_empty() {
            let function = self.function.last().cloned().unwrap_or_default();
            self.found.push((function, call.method.span().start().line));
        }
        syn::visit::visit_expr_method_call(self, call);
    }

    fn visit_macro(&mut self, mac: &'ast syn::Macro) {
        let parser = syn::punctuated::Punctuated::<syn::Expr, syn::Token![,]>::parse_terminated;
        if let Ok(exprs) = syn::parse::Parser::parse2(parser, mac.tokens.clone()) {
            exprs.iter().for_each(|e| self.visit_expr(e));
        }
    }
}

/// Every request of the tests sent outside the contract check and outside the raw list, as
/// "file:line in function".
pub fn unchecked_requests(files: &Files) -> Vec<String> {
    let raw = raw_transport(files);
    let mut found = Vec::new();
    for (path, text) in files.iter().filter(|(p, _)| p.starts_with("tests") && !p.starts_with("tests/architecture")) {
        for (function, line) in senders(text) {
            if !raw.contains(&(display(path), function.clone())) {
                found.push(format!("{}:{line} in {function}", path.display()));
            }
        }
    }
    found
}

fn display(path: &Path) -> String {
    path.display().to_string()
}
