//! How long each function is, from the line of its `fn` to the line of the brace that closes its
//! body, as the parser's spans give them (no brace counting: a `'}'` or a `"{"` is a token).

use syn::spanned::Spanned;
use syn::visit::Visit;

use crate::tree::{is_test_only, item_attrs};

/// A function's name, its first line and its length in lines, and whether it is test code.
#[derive(Debug, Clone, PartialEq)]
pub struct Function {
    pub name: String,
    pub line: usize,
    pub lines: usize,
    pub test: bool,
}

/// Every function with a body in `text`: free functions, methods, trait methods with a default
/// body, and functions nested in others.
pub fn functions(text: &str) -> Result<Vec<Function>, syn::Error> {
    let file = syn::parse_file(text)?;
    let mut finder = Finder { found: Vec::new(), in_test: false };
    finder.visit_file(&file);
    Ok(finder.found)
}

/// `#[test]`, `#[tokio::test]` and the like.
fn is_test_attribute(attr: &syn::Attribute) -> bool {
    attr.path().segments.last().is_some_and(|s| s.ident == "test")
}

struct Finder {
    found: Vec<Function>,
    in_test: bool,
}

impl Finder {
    fn record(&mut self, name: &syn::Ident, fn_token: &syn::token::Fn, block: &syn::Block, attrs: &[syn::Attribute]) {
        let first = fn_token.span().start().line;
        let last = block.brace_token.span.close().end().line;
        let test = self.in_test || is_test_only(attrs) || attrs.iter().any(is_test_attribute);
        self.found.push(Function { name: name.to_string(), line: first, lines: last + 1 - first, test });
    }

    fn within(&mut self, test: bool, visit: impl FnOnce(&mut Self)) {
        let outer = self.in_test;
        self.in_test |= test;
        visit(self);
        self.in_test = outer;
    }
}

impl<'ast> Visit<'ast> for Finder {
    fn visit_item(&mut self, item: &'ast syn::Item) {
        let test = is_test_only(item_attrs(item));
        self.within(test, |f| syn::visit::visit_item(f, item));
    }

    fn visit_item_fn(&mut self, item: &'ast syn::ItemFn) {
        self.record(&item.sig.ident, &item.sig.fn_token, &item.block, &item.attrs);
        let test = is_test_only(&item.attrs) || item.attrs.iter().any(is_test_attribute);
        self.within(test, |f| syn::visit::visit_item_fn(f, item));
    }

    fn visit_impl_item_fn(&mut self, item: &'ast syn::ImplItemFn) {
        self.record(&item.sig.ident, &item.sig.fn_token, &item.block, &item.attrs);
        self.within(is_test_only(&item.attrs), |f| syn::visit::visit_impl_item_fn(f, item));
    }

    fn visit_trait_item_fn(&mut self, item: &'ast syn::TraitItemFn) {
        if let Some(block) = &item.default {
            self.record(&item.sig.ident, &item.sig.fn_token, block, &item.attrs);
        }
        syn::visit::visit_trait_item_fn(self, item);
    }
}
