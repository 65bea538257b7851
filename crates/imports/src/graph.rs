//! The file graph of one crate, its circles (strongly connected components) and its rooms.

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;

use crate::parse::ModuleTree;

/// One import: the file at `from` (index into [`CrateGraph::files`]) names an item of `to` at
/// `line`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Import {
    /// The importing file.
    pub from: usize,
    /// The file that defines the item.
    pub to: usize,
    /// The line of the import in `from`.
    pub line: usize,
}

/// Files (or rooms) that import each other in a circle, with the imports that close it.
#[derive(Debug, Clone)]
pub struct Circle {
    /// The members, sorted.
    pub members: Vec<String>,
    /// Every import between two members, as `file:line -> file`.
    pub imports: Vec<String>,
}

/// The module graph of one crate root.
#[derive(Debug)]
pub struct CrateGraph {
    /// The crate root's name (`daemon`, `daemon::main`).
    pub name: String,
    /// The source files, the root first.
    pub files: Vec<PathBuf>,
    /// Each file's room: its top-level module (`""` for the crate root).
    pub rooms: Vec<String>,
    /// The imports between different files.
    pub imports: Vec<Import>,
}

impl CrateGraph {
    pub(crate) fn new(name: &str, tree: &ModuleTree, imports: Vec<Import>) -> Self {
        let rooms = (0..tree.files.len())
            .map(|file| {
                tree.modules
                    .iter()
                    .find(|m| m.file == file)
                    .and_then(|m| m.path.first().cloned())
                    .unwrap_or_default()
            })
            .collect();
        CrateGraph {
            name: name.to_string(),
            files: tree.files.clone(),
            rooms,
            imports,
        }
    }

    /// The file circles.
    pub fn file_circles(&self) -> Vec<Circle> {
        let edges: BTreeSet<(usize, usize)> = self.imports.iter().map(|i| (i.from, i.to)).collect();
        circles(self.files.len(), &edges)
            .into_iter()
            .map(|members| {
                let set: BTreeSet<usize> = members.iter().copied().collect();
                Circle {
                    members: members.iter().map(|&f| self.file_name(f)).collect(),
                    imports: self
                        .imports
                        .iter()
                        .filter(|i| set.contains(&i.from) && set.contains(&i.to))
                        .map(|i| self.describe(i))
                        .collect(),
                }
            })
            .collect()
    }

    /// The room circles (imports between different top-level modules; the crate root is a room
    /// of its own, `""`).
    pub fn room_circles(&self) -> Vec<Circle> {
        let names = self.room_names();
        let index: BTreeMap<&str, usize> = names
            .iter()
            .enumerate()
            .map(|(i, n)| (n.as_str(), i))
            .collect();
        let room_of = |file: usize| index[self.rooms[file].as_str()];
        let edges: BTreeSet<(usize, usize)> = self
            .imports
            .iter()
            .map(|i| (room_of(i.from), room_of(i.to)))
            .filter(|(a, b)| a != b)
            .collect();
        circles(names.len(), &edges)
            .into_iter()
            .map(|members| {
                let set: BTreeSet<usize> = members.iter().copied().collect();
                Circle {
                    members: members.iter().map(|&r| room_label(&names[r])).collect(),
                    imports: self
                        .imports
                        .iter()
                        .filter(|i| {
                            room_of(i.from) != room_of(i.to)
                                && set.contains(&room_of(i.from))
                                && set.contains(&room_of(i.to))
                        })
                        .map(|i| self.describe(i))
                        .collect(),
                }
            })
            .collect()
    }

    /// The rooms that each room imports from (the crate root shown as `(root)`).
    pub fn room_dependencies(&self) -> BTreeMap<String, BTreeSet<String>> {
        let mut out: BTreeMap<String, BTreeSet<String>> = self
            .room_names()
            .iter()
            .map(|r| (room_label(r), BTreeSet::new()))
            .collect();
        for i in &self.imports {
            let (from, to) = (&self.rooms[i.from], &self.rooms[i.to]);
            if from != to {
                out.entry(room_label(from))
                    .or_default()
                    .insert(room_label(to));
            }
        }
        out
    }

    /// The imports from a room to one it must not use: `order` lists rooms bottom to top, and
    /// a room may import only from rooms below it (the root and unlisted rooms are not judged).
    pub fn upward_imports(&self, order: &[&str]) -> Vec<String> {
        let rank = |room: &str| order.iter().position(|r| *r == room);
        self.imports
            .iter()
            .filter(
                |i| match (rank(&self.rooms[i.from]), rank(&self.rooms[i.to])) {
                    (Some(from), Some(to)) => to > from,
                    _ => false,
                },
            )
            .map(|i| self.describe(i))
            .collect()
    }

    /// Rooms bottom to top (a room after every room it imports from), when there is no room
    /// circle.
    pub fn room_order(&self) -> Option<Vec<String>> {
        let deps = self.room_dependencies();
        let mut placed: Vec<String> = Vec::new();
        while placed.len() < deps.len() {
            let next = deps.iter().find(|(room, uses)| {
                !placed.contains(room) && uses.iter().all(|u| placed.contains(u))
            })?;
            placed.push(next.0.clone());
        }
        Some(placed)
    }

    /// A file's path as shown in reports (from `crates/`).
    pub fn file_name(&self, file: usize) -> String {
        let path = self.files[file].to_string_lossy().into_owned();
        match path.find("crates/") {
            Some(at) => path[at..].to_string(),
            None => path,
        }
    }

    fn room_names(&self) -> Vec<String> {
        let set: BTreeSet<&String> = self.rooms.iter().collect();
        set.into_iter().cloned().collect()
    }

    fn describe(&self, import: &Import) -> String {
        format!(
            "{}:{} -> {}",
            self.file_name(import.from),
            import.line,
            self.file_name(import.to)
        )
    }
}

fn room_label(room: &str) -> String {
    if room.is_empty() {
        "(root)".to_string()
    } else {
        room.to_string()
    }
}

/// The strongly connected components of more than one node (Tarjan's algorithm).
fn circles(nodes: usize, edges: &BTreeSet<(usize, usize)>) -> Vec<Vec<usize>> {
    struct State<'a> {
        edges: &'a BTreeSet<(usize, usize)>,
        index: Vec<Option<usize>>,
        low: Vec<usize>,
        on_stack: Vec<bool>,
        stack: Vec<usize>,
        next: usize,
        out: Vec<Vec<usize>>,
    }
    fn connect(s: &mut State<'_>, v: usize) {
        s.index[v] = Some(s.next);
        s.low[v] = s.next;
        s.next += 1;
        s.stack.push(v);
        s.on_stack[v] = true;
        let targets: Vec<usize> = s.edges.range((v, 0)..(v + 1, 0)).map(|&(_, w)| w).collect();
        for w in targets {
            match s.index[w] {
                None => {
                    connect(s, w);
                    s.low[v] = s.low[v].min(s.low[w]);
                }
                Some(index) if s.on_stack[w] => s.low[v] = s.low[v].min(index),
                Some(_) => {}
            }
        }
        if Some(s.low[v]) == s.index[v] {
            let mut component = Vec::new();
            while let Some(w) = s.stack.pop() {
                s.on_stack[w] = false;
                component.push(w);
                if w == v {
                    break;
                }
            }
            if component.len() > 1 {
                component.sort();
                s.out.push(component);
            }
        }
    }
    let mut state = State {
        edges,
        index: vec![None; nodes],
        low: vec![0; nodes],
        on_stack: vec![false; nodes],
        stack: Vec::new(),
        next: 0,
        out: Vec::new(),
    };
    for v in 0..nodes {
        if state.index[v].is_none() {
            connect(&mut state, v);
        }
    }
    state.out
}
