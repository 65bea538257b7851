//! Reading a crate's module tree: files found through `mod` declarations, and in each module the
//! names it defines, its `use` items and the `crate::`/`super::`/`self::` paths of its code.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use syn::visit::Visit;

/// A source file that cannot be read or parsed, or a `mod` whose file is missing.
#[derive(Debug)]
pub struct ParseError {
    /// The file (and line, when known) at fault.
    pub location: String,
    /// What went wrong.
    pub message: String,
}

impl std::fmt::Display for ParseError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.location, self.message)
    }
}

impl std::error::Error for ParseError {}

/// One `use` leaf: `use a::b::C as D` is the alias `D` for `a::b::C`; a glob has no alias.
#[derive(Debug, Clone)]
pub struct UseEntry {
    /// The name it brings into scope (`None` for `*`).
    pub alias: Option<String>,
    /// The path as written (`self`, `super`, `crate` kept).
    pub path: Vec<String>,
    /// The line of the `use`.
    pub line: usize,
}

/// One module: a file, or an inline `mod name { .. }` inside one.
#[derive(Debug, Default)]
pub struct Module {
    /// The module path from the crate root (empty for the root).
    pub path: Vec<String>,
    /// Index into [`ModuleTree::files`].
    pub file: usize,
    /// Child modules declared here.
    pub children: BTreeSet<String>,
    /// Items defined here (types, functions, traits, constants, statics, macros).
    pub defines: BTreeSet<String>,
    /// The `use` leaves.
    pub uses: Vec<UseEntry>,
    /// Paths in the code that start with `crate`, `super`, `self` or a child module, with lines.
    pub references: Vec<(Vec<String>, usize)>,
}

/// All modules of one crate root.
#[derive(Debug, Default)]
pub struct ModuleTree {
    /// The source files, the root first.
    pub files: Vec<PathBuf>,
    /// The modules, the root first.
    pub modules: Vec<Module>,
}

impl ModuleTree {
    /// Reads the crate whose root file is `root`.
    pub fn read(root: &Path) -> Result<Self, ParseError> {
        let mut tree = ModuleTree::default();
        let dir = root.parent().unwrap_or(Path::new(".")).to_path_buf();
        tree.read_file(root, Vec::new(), dir)?;
        Ok(tree)
    }

    fn read_file(
        &mut self,
        file: &Path,
        path: Vec<String>,
        child_dir: PathBuf,
    ) -> Result<(), ParseError> {
        let text = std::fs::read_to_string(file).map_err(|e| ParseError {
            location: file.display().to_string(),
            message: e.to_string(),
        })?;
        let ast = syn::parse_file(&text).map_err(|e| ParseError {
            location: format!("{}:{}", file.display(), e.span().start().line),
            message: e.to_string(),
        })?;
        self.files.push(file.to_path_buf());
        let file_index = self.files.len() - 1;
        self.read_items(&ast.items, file, file_index, path, child_dir)
    }

    fn read_items(
        &mut self,
        items: &[syn::Item],
        file: &Path,
        file_index: usize,
        path: Vec<String>,
        child_dir: PathBuf,
    ) -> Result<(), ParseError> {
        let module_index = self.modules.len();
        self.modules.push(Module {
            path: path.clone(),
            file: file_index,
            ..Module::default()
        });
        let mut children = Vec::new();
        for item in items.iter().filter(|item| !is_test_only(item)) {
            let module = &mut self.modules[module_index];
            match item {
                syn::Item::Use(item_use) => {
                    let line = item_use.use_token.span.start().line;
                    flatten_use(&item_use.tree, &mut Vec::new(), line, &mut module.uses);
                }
                syn::Item::Mod(item_mod) => {
                    let name = item_mod.ident.to_string();
                    module.children.insert(name.clone());
                    module.defines.insert(name.clone());
                    children.push(item_mod);
                }
                other => {
                    if let Some(name) = defined_name(other) {
                        module.defines.insert(name);
                    }
                    let mut collector = References {
                        children: &module.children,
                        found: Vec::new(),
                    };
                    collector.visit_item(other);
                    let found = collector.found;
                    module.references.extend(found);
                }
            }
        }
        for item_mod in children {
            let name = item_mod.ident.to_string();
            let mut child_path = path.clone();
            child_path.push(name.clone());
            match &item_mod.content {
                Some((_, items)) => {
                    self.read_items(items, file, file_index, child_path, child_dir.join(&name))?;
                }
                None => {
                    let flat = child_dir.join(format!("{name}.rs"));
                    let nested = child_dir.join(&name).join("mod.rs");
                    let (child_file, grandchild_dir) = if flat.is_file() {
                        (flat, child_dir.join(&name))
                    } else if nested.is_file() {
                        (nested, child_dir.join(&name))
                    } else {
                        return Err(ParseError {
                            location: format!(
                                "{}:{}",
                                file.display(),
                                item_mod.ident.span().start().line
                            ),
                            message: format!(
                                "`mod {name};` has no file ({} or {})",
                                flat.display(),
                                nested.display()
                            ),
                        });
                    };
                    self.read_file(&child_file, child_path, grandchild_dir)?;
                }
            }
        }
        Ok(())
    }
}

/// Whether an item is compiled for tests only (`#[cfg(test)]`): test code may build its
/// fixtures from any module, so it is not part of the product's graph.
fn is_test_only(item: &syn::Item) -> bool {
    let attrs = match item {
        syn::Item::Mod(i) => &i.attrs,
        syn::Item::Fn(i) => &i.attrs,
        syn::Item::Use(i) => &i.attrs,
        syn::Item::Impl(i) => &i.attrs,
        syn::Item::Struct(i) => &i.attrs,
        syn::Item::Const(i) => &i.attrs,
        _ => return false,
    };
    attrs.iter().any(|attr| {
        attr.path().is_ident("cfg")
            && attr
                .parse_args::<syn::Ident>()
                .is_ok_and(|ident| ident == "test")
    })
}

/// The name an item defines at module level, if any.
fn defined_name(item: &syn::Item) -> Option<String> {
    let ident = match item {
        syn::Item::Const(i) => &i.ident,
        syn::Item::Enum(i) => &i.ident,
        syn::Item::Fn(i) => &i.sig.ident,
        syn::Item::Static(i) => &i.ident,
        syn::Item::Struct(i) => &i.ident,
        syn::Item::Trait(i) => &i.ident,
        syn::Item::TraitAlias(i) => &i.ident,
        syn::Item::Type(i) => &i.ident,
        syn::Item::Union(i) => &i.ident,
        syn::Item::Macro(i) => i.ident.as_ref()?,
        _ => return None,
    };
    Some(ident.to_string())
}

/// `use a::{b, c::D as E, f::*}` as leaves.
fn flatten_use(
    tree: &syn::UseTree,
    prefix: &mut Vec<String>,
    line: usize,
    out: &mut Vec<UseEntry>,
) {
    match tree {
        syn::UseTree::Path(p) => {
            prefix.push(p.ident.to_string());
            flatten_use(&p.tree, prefix, line, out);
            prefix.pop();
        }
        syn::UseTree::Name(n) => {
            let name = n.ident.to_string();
            let mut path = prefix.clone();
            // `use a::b::{self}` names the module `b` itself.
            let alias = if name == "self" {
                prefix.last().cloned()
            } else {
                path.push(name.clone());
                Some(name)
            };
            out.push(UseEntry { alias, path, line });
        }
        syn::UseTree::Rename(r) => {
            let mut path = prefix.clone();
            if r.ident != "self" {
                path.push(r.ident.to_string());
            }
            out.push(UseEntry {
                alias: Some(r.rename.to_string()),
                path,
                line,
            });
        }
        syn::UseTree::Glob(_) => out.push(UseEntry {
            alias: None,
            path: prefix.clone(),
            line,
        }),
        syn::UseTree::Group(g) => {
            for tree in &g.items {
                flatten_use(tree, prefix, line, out);
            }
        }
    }
}

/// Collects the code's paths that name this crate's modules.
struct References<'a> {
    children: &'a BTreeSet<String>,
    found: Vec<(Vec<String>, usize)>,
}

impl<'ast> Visit<'ast> for References<'_> {
    fn visit_path(&mut self, path: &'ast syn::Path) {
        let segments: Vec<String> = path.segments.iter().map(|s| s.ident.to_string()).collect();
        if segments.len() > 1 && path.leading_colon.is_none() {
            let first = segments[0].as_str();
            if matches!(first, "crate" | "super" | "self") || self.children.contains(first) {
                let line = path
                    .segments
                    .first()
                    .map(|s| s.ident.span().start().line)
                    .unwrap_or(0);
                self.found.push((segments, line));
            }
        }
        syn::visit::visit_path(self, path);
    }

    fn visit_item_mod(&mut self, _: &'ast syn::ItemMod) {
        // Inline modules are read as modules of their own.
    }
}
