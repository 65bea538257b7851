//! From paths as written to the files that define what they name: `crate`, `super` and `self`
//! made absolute, child modules walked, re-exports (`pub use`, globs) followed to the definition.

use crate::graph::Import;
use crate::parse::{Module, ModuleTree};

/// How many re-exports a path may pass through before it is taken as resolved where it is.
const MAX_HOPS: usize = 16;

/// Every import between two different files of the tree.
pub fn imports(tree: &ModuleTree) -> Vec<Import> {
    let mut out = Vec::new();
    for module in &tree.modules {
        let written = module
            .uses
            .iter()
            .map(|u| (&u.path, u.line))
            .chain(module.references.iter().map(|(p, l)| (p, *l)));
        for (path, line) in written {
            let Some(absolute) = absolute(module, path) else {
                continue;
            };
            let Some(target) = locate(tree, &absolute, 0) else {
                continue;
            };
            let to = tree.modules[target].file;
            if to != module.file {
                out.push(Import {
                    from: module.file,
                    to,
                    line,
                });
            }
        }
    }
    out
}

/// `path` as seen from `module`, from the crate root; `None` when it names another crate.
fn absolute(module: &Module, path: &[String]) -> Option<Vec<String>> {
    let (first, rest) = path.split_first()?;
    match first.as_str() {
        "crate" => Some(rest.to_vec()),
        "self" => Some([module.path.as_slice(), rest].concat()),
        "super" => {
            let mut base = module.path.clone();
            base.pop()?;
            let mut rest = rest;
            while rest.first().is_some_and(|s| s == "super") {
                base.pop()?;
                rest = &rest[1..];
            }
            Some([base.as_slice(), rest].concat())
        }
        name if module.children.contains(name) => Some([module.path.as_slice(), path].concat()),
        name => {
            // A name brought in by this module's own `use`: expand it.
            let entry = module
                .uses
                .iter()
                .find(|u| u.alias.as_deref() == Some(name))?;
            if entry.path.first().is_none_or(|first| first == name) {
                return None; // `use other_crate;` or `use other_crate::name;`
            }
            let expanded = [entry.path.as_slice(), rest].concat();
            absolute(module, &expanded)
        }
    }
}

/// The module that defines what the absolute `path` names.
fn locate(tree: &ModuleTree, path: &[String], hops: usize) -> Option<usize> {
    let mut current = index_of(tree, &[])?;
    for (i, segment) in path.iter().enumerate() {
        let module = &tree.modules[current];
        if module.children.contains(segment) {
            let mut child = module.path.clone();
            child.push(segment.clone());
            current = index_of(tree, &child)?;
            continue;
        }
        if module.defines.contains(segment) || hops >= MAX_HOPS {
            return Some(current);
        }
        let rest = &path[i + 1..];
        // A re-export under this name.
        if let Some(entry) = module
            .uses
            .iter()
            .find(|u| u.alias.as_deref() == Some(segment.as_str()))
        {
            let target = [entry.path.as_slice(), rest].concat();
            return match absolute(module, &target) {
                Some(absolute) => locate(tree, &absolute, hops + 1),
                None => Some(current),
            };
        }
        // A glob re-export that has the name.
        for glob in module.uses.iter().filter(|u| u.alias.is_none()) {
            let mut target = glob.path.clone();
            target.push(segment.clone());
            target.extend_from_slice(rest);
            if let Some(absolute) = absolute(module, &target) {
                if let Some(found) = locate(tree, &absolute, hops + 1) {
                    let found_module = &tree.modules[found];
                    if found_module.defines.contains(segment)
                        || found_module.path.ends_with(std::slice::from_ref(segment))
                    {
                        return Some(found);
                    }
                }
            }
        }
        return Some(current);
    }
    Some(current)
}

fn index_of(tree: &ModuleTree, path: &[String]) -> Option<usize> {
    tree.modules.iter().position(|m| m.path == path)
}
