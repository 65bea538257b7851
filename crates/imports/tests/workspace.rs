//! The workspace's own imports: no circle of files in any crate, no circle of rooms, and the
//! daemon's rooms in their declared order (a room imports only from the rooms below it).

use std::path::PathBuf;

fn workspace() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .expect("the workspace root")
}

fn graphs() -> Vec<trical_imports::CrateGraph> {
    let roots = trical_imports::workspace_roots(&workspace()).expect("the crates");
    assert!(roots.len() >= 12, "found only {} crate roots", roots.len());
    roots
        .iter()
        .map(|(name, root)| trical_imports::crate_graph(name, root).expect("parsed"))
        .collect()
}

#[test]
fn no_crate_has_a_file_circle_or_a_room_circle() {
    let mut found = Vec::new();
    for graph in graphs() {
        for circle in graph.file_circles().iter().chain(&graph.room_circles()) {
            found.push(format!(
                "{}: {}\n    {}",
                graph.name,
                circle.members.join(", "),
                circle.imports.join("\n    ")
            ));
        }
    }
    assert!(found.is_empty(), "import circles:\n{}", found.join("\n"));
}

/// The daemon's rooms, bottom to top, as its lib.rs and ARCHITECTURE.md draw them.
const DAEMON_ROOMS: [&str; 7] = ["common", "config", "bench", "ops", "run", "history", "api"];

#[test]
fn the_daemon_s_rooms_import_only_downwards() {
    let graph = graphs()
        .into_iter()
        .find(|g| g.name == "daemon")
        .expect("the daemon crate");
    let mut rooms: Vec<&str> = graph.rooms.iter().map(String::as_str).collect();
    rooms.sort_unstable();
    rooms.dedup();
    assert_eq!(
        rooms,
        ["", "api", "bench", "common", "config", "history", "ops", "run"],
        "the daemon's top level is its lib.rs and its seven rooms"
    );
    let upward = graph.upward_imports(&DAEMON_ROOMS);
    assert!(
        upward.is_empty(),
        "imports from a lower room up:\n{}",
        upward.join("\n")
    );
}

/// The checker sees a circle when there is one: two modules that import each other, through a
/// re-export, and a room that imports from the room above it.
#[test]
fn a_planted_circle_is_found() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path();
    std::fs::write(
        src.join("lib.rs"),
        "mod low;\nmod high;\npub use high::High;\n",
    )
    .unwrap();
    std::fs::write(src.join("low.rs"), "pub struct Low(pub crate::High);\n").unwrap();
    std::fs::write(
        src.join("high.rs"),
        "use crate::low::Low;\npub struct High;\nfn f(_: Low) {}\n",
    )
    .unwrap();
    let graph = trical_imports::crate_graph("planted", &src.join("lib.rs")).unwrap();
    let circles = graph.file_circles();
    assert_eq!(circles.len(), 1, "{circles:?}");
    assert!(circles[0].members.iter().any(|m| m.ends_with("low.rs")));
    assert!(circles[0].members.iter().any(|m| m.ends_with("high.rs")));
    assert_eq!(graph.room_circles().len(), 1);
    let upward = graph.upward_imports(&["low", "high"]);
    assert_eq!(upward.len(), 1, "{upward:?}");
    assert!(upward[0].contains("low.rs:1 -> "), "{upward:?}");
}

/// Test code (`#[cfg(test)]`) may build its fixtures from any module: it is not in the graph.
#[test]
fn test_modules_are_not_imports() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path();
    std::fs::write(src.join("lib.rs"), "mod low;\nmod high;\n").unwrap();
    std::fs::write(
        src.join("low.rs"),
        "pub struct Low;\n#[cfg(test)]\nmod tests {\n    use crate::high::High;\n}\n",
    )
    .unwrap();
    std::fs::write(
        src.join("high.rs"),
        "use crate::low::Low;\npub struct High(Low);\n",
    )
    .unwrap();
    let graph = trical_imports::crate_graph("tests", &src.join("lib.rs")).unwrap();
    assert!(graph.file_circles().is_empty());
    assert_eq!(graph.imports.len(), 1);
}
