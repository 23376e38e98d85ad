//! The crate keeps the shape docs/ARCHITECTURE.md gives it: stages import only `model`, `error`
//! and the shared helpers (never another stage), helpers import no stage, only
//! `pipeline` knows every stage, and `unsafe` lives in the FFI bridges and the
//! isolation module alone; no two files of a module import each other, however
//! indirectly, and no source file is longer than a reader takes in.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const STAGES: &[&str] = &[
    "io",
    "imageops",
    "labelling",
    "surface",
    "mesh",
    "export",
    "report",
    "phantom",
];
/// What a stage may import besides itself.
const FOUNDATION: &[&str] = &["model", "error", "shared"];

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The module path of a file under `src/`: `src/mesh/tetgen/mod.rs` is
/// `["mesh", "tetgen"]`, `src/surface/net.rs` is `["surface", "net"]`.
fn module_path(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).unwrap();
    let mut parts: Vec<String> = rel
        .iter()
        .map(|p| p.to_string_lossy().trim_end_matches(".rs").to_string())
        .collect();
    if parts
        .last()
        .is_some_and(|p| p == "mod" || p == "lib" || p == "main")
    {
        parts.pop();
    }
    parts
}

/// Source text without comments (line comments and doc comments), so that prose
/// naming a module does not count as an import.
fn code(text: &str) -> String {
    text.lines()
        .map(|l| match l.find("//") {
            Some(i) => &l[..i],
            None => l,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn ident_at(text: &str) -> String {
    text.chars()
        .take_while(|c| c.is_alphanumeric() || *c == '_')
        .collect()
}

/// Every `super::` chain in `code`: how many levels it climbs, and the code after it.
fn super_chains(code: &str) -> impl Iterator<Item = (usize, &str)> {
    code.match_indices("super::").filter_map(|(i, _)| {
        // Only the start of a chain.
        if code[..i].ends_with("super::") {
            return None;
        }
        let mut rest = &code[i..];
        let mut climbs = 0;
        while let Some(r) = rest.strip_prefix("super::") {
            climbs += 1;
            rest = r;
        }
        Some((climbs, rest))
    })
}

/// The crate's top-level modules a file refers to: `crate::x`, `crate::{x, y::z}`
/// and `super::` chains that climb out of the file's own top-level module.
fn referenced_modules(code: &str, module: &[String]) -> BTreeSet<String> {
    let mut found = BTreeSet::new();
    for (i, _) in code.match_indices("crate::") {
        let rest = &code[i + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            let mut depth = 0;
            let mut item_start = true;
            for (k, c) in group.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => break,
                    '}' => depth -= 1,
                    ',' if depth == 0 => {
                        item_start = true;
                        continue;
                    }
                    _ => {}
                }
                if item_start && (c.is_alphanumeric() || c == '_') {
                    found.insert(ident_at(&group[k..]));
                    item_start = false;
                }
            }
        } else {
            found.insert(ident_at(rest));
        }
    }
    for (climbs, rest) in super_chains(code) {
        // `super` from a file's module is its parent: climbing the whole module path
        // reaches the crate root, where the next name is a top-level module.
        if climbs >= module.len() {
            let name = ident_at(rest);
            if !name.is_empty() {
                found.insert(name);
            }
        }
    }
    found
}

fn sources() -> (PathBuf, Vec<PathBuf>) {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files.sort();
    (src, files)
}

#[test]
fn stages_import_only_the_model_the_errors_and_the_shared_helpers() {
    let (src, files) = sources();
    let mut violations = Vec::new();
    for file in &files {
        let module = module_path(&src, file);
        let Some(top) = module.first().cloned() else {
            continue;
        };
        let allowed: Vec<&str> = if STAGES.contains(&top.as_str()) {
            FOUNDATION.to_vec()
        } else if top == "shared" {
            vec!["model", "error"]
        } else if top == "model" {
            vec!["error"]
        } else {
            continue; // pipeline and the front ends may use everything
        };
        let text = std::fs::read_to_string(file).unwrap();
        for name in referenced_modules(&code(&text), &module) {
            let known = STAGES.contains(&name.as_str())
                || ["model", "error", "shared", "pipeline", "capi"].contains(&name.as_str());
            if known && name != top && !allowed.contains(&name.as_str()) {
                violations.push(format!("{} uses crate::{name}", file.display()));
            }
        }
    }
    assert!(
        violations.is_empty(),
        "stage imports another stage (go through model, or move the helper to shared):\n{}",
        violations.join("\n")
    );
}

#[test]
fn unsafe_code_stays_in_the_bridges_and_the_isolation_module() {
    let (src, files) = sources();
    let allowed = |rel: &Path| {
        rel.file_name().is_some_and(|n| n == "ffi.rs")
            || rel.starts_with("shared/isolate")
            || rel.starts_with("capi")
    };
    let mut offenders = Vec::new();
    for file in &files {
        let rel = file.strip_prefix(&src).unwrap();
        let text = code(&std::fs::read_to_string(file).unwrap());
        if (text.contains("unsafe ") || text.contains("unsafe{")) && !allowed(rel) {
            offenders.push(rel.display().to_string());
        }
    }
    assert!(
        offenders.is_empty(),
        "unsafe outside the bridges: {offenders:?}"
    );
    let lib = std::fs::read_to_string(src.join("lib.rs")).unwrap();
    assert!(lib.contains("#![deny(unsafe_code)]"));
}

#[test]
fn the_checks_see_what_they_look_for() {
    let module = vec!["surface".to_string(), "seeds".to_string()];
    let found = referenced_modules(
        &code("use crate::{model::X, labelling::{a, b}};\nlet x = super::super::mesh::y; // crate::io\n"),
        &module,
    );
    assert_eq!(
        found,
        ["labelling", "mesh", "model"]
            .map(String::from)
            .into_iter()
            .collect()
    );
    let from_mod = referenced_modules("use super::report::x;", &["export".to_string()]);
    assert!(from_mod.contains("report"));
    let inside = referenced_modules("use super::net::Net;", &module);
    assert!(inside.is_empty(), "{inside:?}");
}

/// Longest source file, in lines: past it, a file holds more than one concept.
const MAX_FILE_LINES: usize = 600;

#[test]
fn no_source_file_is_longer_than_the_bound() {
    let (src, files) = sources();
    let long: Vec<String> = files
        .iter()
        .filter_map(|f| {
            let lines = std::fs::read_to_string(f).unwrap().lines().count();
            (lines > MAX_FILE_LINES).then(|| {
                format!(
                    "{} ({lines} lines)",
                    f.strip_prefix(&src).unwrap().display()
                )
            })
        })
        .collect();
    assert!(
        long.is_empty(),
        "split these by concept (at most {MAX_FILE_LINES} lines): {long:?}"
    );
}

/// Longest function, in lines from its `fn` to its closing brace: past it, a
/// function does more than one thing.
const MAX_FUNCTION_LINES: usize = 121;

/// The functions of a rustfmt-formatted file with a body, as (name, first line
/// from 1, lines): the body ends at the first `}` line at the `fn`'s indent.
fn function_lengths(text: &str) -> Vec<(String, usize, usize)> {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        let line = lines[i];
        let indent = line.len() - line.trim_start().len();
        let words: Vec<&str> = line.split_whitespace().collect();
        let at = words.iter().position(|w| *w == "fn");
        let is_fn = at.is_some_and(|k| {
            words[..k].iter().all(|w| {
                w.starts_with("pub") || ["const", "unsafe", "async", "extern", "\"C\""].contains(w)
            })
        });
        if !is_fn {
            i += 1;
            continue;
        }
        let name = ident_at(words[at.unwrap() + 1]);
        // The signature may span lines: it ends at `{` (a body) or `;` (none).
        let mut open = i;
        while open < lines.len() && !lines[open].trim_end().ends_with('{') {
            if lines[open].trim_end().ends_with(';') {
                break;
            }
            open += 1;
        }
        if open >= lines.len() || !lines[open].trim_end().ends_with('{') {
            i = open + 1;
            continue;
        }
        let close = (open + 1..lines.len())
            .find(|&k| {
                let l = lines[k];
                l.len() - l.trim_start().len() == indent && l.trim_start().starts_with('}')
            })
            .unwrap_or(lines.len() - 1);
        out.push((name, i + 1, close - i + 1));
        i = close + 1;
    }
    out
}

#[test]
fn no_function_is_longer_than_the_bound() {
    let (src, files) = sources();
    let mut long = Vec::new();
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        for (name, line, length) in function_lengths(&text) {
            if length > MAX_FUNCTION_LINES {
                long.push(format!(
                    "{}:{line} {name} ({length} lines)",
                    f.strip_prefix(&src).unwrap().display()
                ));
            }
        }
    }
    assert!(
        long.is_empty(),
        "split these into steps of their own (at most {MAX_FUNCTION_LINES} lines): {long:?}"
    );
}

#[test]
fn the_function_lengths_are_counted_from_fn_to_its_brace() {
    let text = "impl X {\n    pub(crate) fn a(\n        x: u32,\n    ) -> u32 {\n        x\n    }\n\n    fn b(&self);\n}\n\nconst fn c() {\n    if true {\n    }\n}\n";
    assert_eq!(
        function_lengths(text),
        vec![("a".to_string(), 2, 5), ("c".to_string(), 11, 4)]
    );
}

/// The module paths a file's code names, as far as they are modules of the
/// crate: `super::` chains climbed from the file's module, and `crate::` paths.
fn module_references(
    code: &str,
    module: &[String],
    modules: &BTreeSet<Vec<String>>,
) -> BTreeSet<Vec<String>> {
    let path_after = |rest: &str| -> Vec<String> {
        let mut parts = Vec::new();
        let mut rest = rest;
        loop {
            let ident = ident_at(rest);
            if ident.is_empty() {
                break;
            }
            rest = &rest[ident.len()..];
            parts.push(ident);
            match rest.strip_prefix("::") {
                Some(r) => rest = r,
                None => break,
            }
        }
        parts
    };
    let mut found = BTreeSet::new();
    let mut resolve = |mut path: Vec<String>| {
        while !path.is_empty() && !modules.contains(&path) {
            path.pop();
        }
        if !path.is_empty() {
            found.insert(path);
        }
    };
    for (climbs, rest) in super_chains(code) {
        if climbs <= module.len() {
            let mut path = module[..module.len() - climbs].to_vec();
            path.extend(path_after(rest));
            resolve(path);
        }
    }
    for (i, _) in code.match_indices("crate::") {
        resolve(path_after(&code[i + "crate::".len()..]));
    }
    found
}

#[test]
fn no_two_files_of_a_module_import_each_other() {
    let (src, files) = sources();
    let paths: Vec<Vec<String>> = files.iter().map(|f| module_path(&src, f)).collect();
    let modules: BTreeSet<Vec<String>> = paths.iter().cloned().collect();
    // An edge between the two children of the closest common module that hold the
    // importing file and the imported module (a parent and its own children are
    // one concept: mod.rs declares them).
    let mut edges: BTreeMap<Vec<String>, BTreeSet<Vec<String>>> = BTreeMap::new();
    for (file, module) in files.iter().zip(&paths) {
        let text = code(&std::fs::read_to_string(file).unwrap());
        for target in module_references(&text, module, &modules) {
            let common = module
                .iter()
                .zip(&target)
                .take_while(|(a, b)| a == b)
                .count();
            if common < module.len() && common < target.len() {
                let from = module[..=common].to_vec();
                let to = target[..=common].to_vec();
                edges.entry(from).or_default().insert(to);
            }
        }
    }
    // A circle: a module that reaches itself.
    let mut circles = Vec::new();
    for start in edges.keys() {
        let mut seen = BTreeSet::new();
        let mut stack: Vec<Vec<String>> = edges[start].iter().cloned().collect();
        while let Some(m) = stack.pop() {
            if &m == start {
                circles.push(start.join("::"));
                break;
            }
            if seen.insert(m.clone()) {
                stack.extend(edges.get(&m).into_iter().flatten().cloned());
            }
        }
    }
    assert!(
        circles.is_empty(),
        "modules in an import circle (move what both need into a file of its own): {circles:?}"
    );
}

#[test]
fn the_circle_check_resolves_paths_to_modules() {
    let modules: BTreeSet<Vec<String>> = [
        vec!["surface"],
        vec!["surface", "patch"],
        vec!["surface", "remesh"],
        vec!["surface", "remesh", "volume"],
    ]
    .into_iter()
    .map(|p| p.into_iter().map(String::from).collect())
    .collect();
    let module: Vec<String> = ["surface", "remesh", "volume"].map(String::from).to_vec();
    let found = module_references(
        "use super::super::patch::PatchTriangle;\nuse super::Pass;\nuse crate::surface::remesh::x;",
        &module,
        &modules,
    );
    let expected: BTreeSet<Vec<String>> = [vec!["surface", "patch"], vec!["surface", "remesh"]]
        .into_iter()
        .map(|p| p.into_iter().map(String::from).collect())
        .collect();
    assert_eq!(found, expected);
}
