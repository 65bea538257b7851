//! # trical-imports
//!
//! The workspace's module graph, read from the source: which file imports which, and whether the
//! imports run one way. It parses every crate's modules with `syn` (from `lib.rs`/`main.rs`
//! through their `mod` declarations), resolves each `use` and each `crate::`/`super::`/`self::`
//! path in the code to the file that defines the item (following re-exports, so a `mod.rs` that
//! re-exports its children is not a circle), and reports:
//!
//! - **file circles**: a set of files each reachable from the others by imports (Tarjan's
//!   strongly connected components), with every import inside it at `file:line`;
//! - **room circles**: the same between a crate's rooms (its top-level modules), and the rooms in
//!   an order bottom to top ([`CrateGraph::room_order`]).
//!
//! Invariant: this crate reads source text only; it never builds or links what it reads. Paths
//! inside macro invocations are not seen (a known, small blind spot: the crates import their
//! types with `use`).

#![warn(missing_docs)]

mod graph;
mod parse;
mod resolve;

pub use graph::{Circle, CrateGraph, Import};
pub use parse::ParseError;

use std::path::{Path, PathBuf};

/// The module graph of one crate root (a library or a binary target).
pub fn crate_graph(name: &str, root_file: &Path) -> Result<CrateGraph, ParseError> {
    let tree = parse::ModuleTree::read(root_file)?;
    let imports = resolve::imports(&tree);
    Ok(CrateGraph::new(name, &tree, imports))
}

/// Every crate root of the workspace at `workspace` (`crates/*/src/lib.rs`, `src/main.rs`
/// and `src/bin/*.rs`), named `package` or `package::bin`.
pub fn workspace_roots(workspace: &Path) -> std::io::Result<Vec<(String, PathBuf)>> {
    let mut roots = Vec::new();
    let mut crates: Vec<PathBuf> = std::fs::read_dir(workspace.join("crates"))?
        .filter_map(|entry| entry.ok().map(|e| e.path()))
        .filter(|path| path.join("Cargo.toml").is_file())
        .collect();
    crates.sort();
    for dir in crates {
        let name = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let src = dir.join("src");
        if src.join("lib.rs").is_file() {
            roots.push((name.clone(), src.join("lib.rs")));
        }
        if src.join("main.rs").is_file() {
            roots.push((format!("{name}::main"), src.join("main.rs")));
        }
        if let Ok(bins) = std::fs::read_dir(src.join("bin")) {
            let mut bins: Vec<PathBuf> = bins
                .filter_map(|entry| entry.ok().map(|e| e.path()))
                .filter(|path| path.extension().is_some_and(|e| e == "rs"))
                .collect();
            bins.sort();
            for bin in bins {
                let stem = bin
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_default();
                roots.push((format!("{name}::{stem}"), bin));
            }
        }
    }
    Ok(roots)
}
