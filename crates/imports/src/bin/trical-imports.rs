//! `trical-imports [WORKSPACE]`: every crate's rooms in order and any import circle, with
//! file:line. Exits 1 when a crate has a file circle or a room circle.

use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    let workspace = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../.."));
    let workspace = workspace.canonicalize().unwrap_or(workspace);
    let roots = match trical_imports::workspace_roots(&workspace) {
        Ok(roots) => roots,
        Err(e) => {
            eprintln!("{}: cannot list crates: {e}", workspace.display());
            return ExitCode::FAILURE;
        }
    };
    let mut circles = 0;
    for (name, root) in roots {
        let graph = match trical_imports::crate_graph(&name, &root) {
            Ok(graph) => graph,
            Err(e) => {
                eprintln!("{e}");
                return ExitCode::FAILURE;
            }
        };
        let file_circles = graph.file_circles();
        let room_circles = graph.room_circles();
        circles += file_circles.len() + room_circles.len();
        println!(
            "{name}: {} files, {} imports, {} file circles, {} room circles",
            graph.files.len(),
            graph.imports.len(),
            file_circles.len(),
            room_circles.len()
        );
        if let Some(order) = graph.room_order() {
            if order.len() > 1 {
                println!("  rooms, bottom to top: {}", order.join(" < "));
            }
        }
        for circle in file_circles.iter().chain(&room_circles) {
            println!("  circle: {}", circle.members.join(", "));
            for import in &circle.imports {
                println!("    {import}");
            }
        }
    }
    if circles == 0 {
        println!("no import circle in any crate");
        ExitCode::SUCCESS
    } else {
        println!("{circles} import circles");
        ExitCode::FAILURE
    }
}
