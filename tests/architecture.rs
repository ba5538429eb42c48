//! The crate's layers point one way: a module imports only modules of lower layers (or of its
//! own layer, without a cycle). Read from the source, so a new upward `use` fails here with the
//! file that made it, instead of growing the import circle this layout replaced.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Top-level modules by layer, lowest first (the table in `src/lib.rs` and
/// `docs/architecture.md`).
const LAYERS: [&[&str]; 8] = [
    &["error", "validate", "io", "rng", "stats", "run_dir"],
    &["sim"],
    &["planning", "plot"],
    &["env", "rl", "drive", "worldgen"],
    &["config"],
    &["experiment"],
    &["train", "eval", "sweep", "export"],
    &["cli"],
];

fn layer(module: &str) -> Option<usize> {
    LAYERS.iter().position(|l| l.contains(&module))
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let p = entry.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
}

/// The top-level module a source file belongs to (`src/sim/world.rs` -> `sim`).
fn owner(src: &Path, file: &Path) -> Option<String> {
    let rel = file.strip_prefix(src).ok()?;
    let first = rel.components().next()?.as_os_str().to_string_lossy().into_owned();
    let name = first.trim_end_matches(".rs").to_string();
    (name != "lib" && name != "main").then_some(name)
}

/// Top-level modules named by `crate::NAME` paths in code (comments are skipped, so a doc link
/// to a higher module is no dependency).
fn references(text: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for line in text.lines() {
        let code = line.trim_start();
        if code.starts_with("//") {
            continue;
        }
        let mut rest = code;
        while let Some(i) = rest.find("crate::") {
            rest = &rest[i + "crate::".len()..];
            if let Some(group) = rest.strip_prefix('{') {
                // `use crate::{a, b::c}`: every first segment in the group.
                let end = group.find('}').unwrap_or(group.len());
                for item in group[..end].split(',') {
                    let first: String = item.trim().chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
                    if !first.is_empty() {
                        out.insert(first);
                    }
                }
            } else {
                let first: String = rest.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
                if !first.is_empty() {
                    out.insert(first);
                }
            }
        }
    }
    out
}

fn graph() -> BTreeMap<String, BTreeMap<String, PathBuf>> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files.sort();
    let mut edges: BTreeMap<String, BTreeMap<String, PathBuf>> = BTreeMap::new();
    for f in files {
        let Some(from) = owner(&src, &f) else { continue };
        let text = std::fs::read_to_string(&f).unwrap();
        for to in references(&text) {
            if to != from {
                edges.entry(from.clone()).or_default().entry(to).or_insert_with(|| f.clone());
            }
        }
    }
    edges
}

#[test]
fn every_module_is_placed_in_a_layer() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let unplaced: BTreeSet<String> =
        files.iter().filter_map(|f| owner(&src, f)).filter(|m| layer(m).is_none()).collect();
    assert!(unplaced.is_empty(), "modules missing from LAYERS: {unplaced:?}");
}

#[test]
fn imports_point_down_the_layers() {
    let mut upward = Vec::new();
    for (from, tos) in graph() {
        for (to, file) in tos {
            if let (Some(a), Some(b)) = (layer(&from), layer(&to))
                && b > a
            {
                upward.push(format!("{} imports {to} (layer {b}) from {from} (layer {a})", file.display()));
            }
        }
    }
    assert!(upward.is_empty(), "imports that point up:\n{}", upward.join("\n"));
}

#[test]
fn no_import_cycle_between_top_level_modules() {
    let edges = graph();
    // Depth-first search for a back edge; the layer test already covers edges across layers,
    // this one covers siblings of one layer.
    fn visit<'a>(
        node: &'a str,
        edges: &'a BTreeMap<String, BTreeMap<String, PathBuf>>,
        stack: &mut Vec<&'a str>,
        done: &mut BTreeSet<&'a str>,
    ) -> Option<Vec<String>> {
        if let Some(i) = stack.iter().position(|n| *n == node) {
            return Some(stack[i..].iter().map(|s| s.to_string()).chain([node.to_string()]).collect());
        }
        if done.contains(node) {
            return None;
        }
        stack.push(node);
        for next in edges.get(node).into_iter().flat_map(|m| m.keys()) {
            if let Some(cycle) = visit(next, edges, stack, done) {
                return Some(cycle);
            }
        }
        stack.pop();
        done.insert(node);
        None
    }
    let mut done = BTreeSet::new();
    for node in edges.keys() {
        if let Some(cycle) = visit(node, &edges, &mut Vec::new(), &mut done) {
            panic!("import cycle: {}", cycle.join(" -> "));
        }
    }
}

#[test]
fn the_reader_sees_groups_and_skips_comments() {
    let r = references("use crate::{sim::world::World, io};\n/// see [`crate::cli`]\nlet x = crate::rng::stream(1);");
    assert_eq!(r.into_iter().collect::<Vec<_>>(), ["io", "rng", "sim"]);
}
