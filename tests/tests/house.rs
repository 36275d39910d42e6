//! The house has no import circle: in every crate of the workspace, the module files that name
//! each other (`crate::a::b`, `super::x`, `self::x` paths, in `use` lines or inline) form no
//! cycle, so each file builds on what is below it. Unit tests inside files (`#[cfg(test)] mod`)
//! and comments are left out, as are `tests/`, `benches/` and the binaries.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

type Module = Vec<String>;

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The module a file is, or `None` for a binary.
fn module_of(src: &Path, file: &Path) -> Option<Module> {
    let rel = file.strip_prefix(src).ok()?.with_extension("");
    let mut m: Module = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if m.first().is_some_and(|c| c == "bin") {
        return None;
    }
    if m.last()
        .is_some_and(|c| c == "mod" || c == "lib" || c == "main")
    {
        m.pop();
    }
    Some(m)
}

/// The text without comments and `#[cfg(test)] mod x { ... }` blocks.
fn code(text: &str) -> String {
    let no_comments: String = text
        .lines()
        .map(|l| l.find("//").map_or(l, |i| &l[..i]))
        .collect::<Vec<_>>()
        .join("\n");
    let mut out = String::new();
    let mut rest = no_comments.as_str();
    while let Some(i) = rest.find("#[cfg(test)]") {
        out.push_str(&rest[..i]);
        let after = &rest[i + "#[cfg(test)]".len()..];
        let trimmed = after.trim_start();
        let is_mod = trimmed.starts_with("mod ") || trimmed.starts_with("pub mod ");
        match (is_mod, trimmed.find('{'), trimmed.find(';')) {
            (true, Some(open), semi) if semi.is_none_or(|s| s > open) => {
                let body = &trimmed[open + 1..];
                let mut depth = 1;
                let mut end = body.len();
                for (k, ch) in body.char_indices() {
                    depth += match ch {
                        '{' => 1,
                        '}' => -1,
                        _ => 0,
                    };
                    if depth == 0 {
                        end = k + 1;
                        break;
                    }
                }
                rest = &body[end..];
            }
            _ => rest = after,
        }
    }
    out.push_str(rest);
    out
}

/// Every `crate::`, `super::` or `self::` path in `text`, as (head, segments).
fn paths(text: &str) -> Vec<(String, Vec<String>)> {
    let ident = |c: char| c.is_alphanumeric() || c == '_';
    let mut out = Vec::new();
    for head in ["crate", "super", "self"] {
        let pat = format!("{head}::");
        let mut from = 0;
        while let Some(i) = text[from..].find(&pat) {
            let at = from + i;
            from = at + pat.len();
            // Not a word's end, nor the middle of a longer path (`super::super::x`).
            if text[..at].chars().next_back().is_some_and(ident) || text[..at].ends_with("::") {
                continue;
            }
            let mut segs = Vec::new();
            let mut rest = &text[at + head.len()..];
            while let Some(r) = rest.strip_prefix("::") {
                let n = r.find(|c: char| !ident(c)).unwrap_or(r.len());
                if n == 0 {
                    break;
                }
                segs.push(r[..n].to_string());
                rest = &r[n..];
            }
            if !segs.is_empty() {
                out.push((head.to_string(), segs));
            }
        }
    }
    out
}

/// The module files of the crate at `src` and the module files each one names.
fn imports(src: &Path) -> BTreeMap<Module, BTreeSet<Module>> {
    let mut files = Vec::new();
    rust_files(src, &mut files);
    let modules: BTreeMap<Module, PathBuf> = files
        .into_iter()
        .filter_map(|f| module_of(src, &f).map(|m| (m, f)))
        .collect();
    let mut edges = BTreeMap::new();
    for (m, file) in &modules {
        let text = code(&std::fs::read_to_string(file).expect("a source file"));
        let is_mod_file = file
            .file_name()
            .is_some_and(|n| n == "mod.rs" || n == "lib.rs" || n == "main.rs");
        let mut to = BTreeSet::new();
        for (head, segs) in paths(&text) {
            let mut full: Module = match head.as_str() {
                "crate" => Vec::new(),
                "self" => m.clone(),
                _ if is_mod_file => m[..m.len().saturating_sub(1)].to_vec(),
                _ => m[..m.len().saturating_sub(1)].to_vec(),
            };
            // `super::super::x`: each further `super` goes one module up.
            let mut segs = segs.as_slice();
            while let Some(rest) = segs.strip_prefix(&["super".to_string()][..]) {
                full.pop();
                segs = rest;
            }
            full.extend(segs.iter().cloned());
            // The longest prefix that is a module file, not this one or one of its parents.
            for k in (1..=full.len()).rev() {
                let t = &full[..k];
                if modules.contains_key(t) && t != m.as_slice() && !m.starts_with(t) {
                    to.insert(t.to_vec());
                    break;
                }
            }
        }
        edges.insert(m.clone(), to);
    }
    edges
}

/// A cycle among `edges`, if there is one.
fn cycle(edges: &BTreeMap<Module, BTreeSet<Module>>) -> Option<Vec<Module>> {
    fn visit(
        m: &Module,
        edges: &BTreeMap<Module, BTreeSet<Module>>,
        state: &mut BTreeMap<Module, u8>,
        stack: &mut Vec<Module>,
    ) -> Option<Vec<Module>> {
        state.insert(m.clone(), 1);
        stack.push(m.clone());
        for n in edges.get(m).into_iter().flatten() {
            match state.get(n).copied().unwrap_or(0) {
                0 => {
                    if let Some(c) = visit(n, edges, state, stack) {
                        return Some(c);
                    }
                }
                1 => {
                    let at = stack.iter().position(|x| x == n).unwrap_or(0);
                    return Some(stack[at..].to_vec());
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(m.clone(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for m in edges.keys() {
        if state.get(m).copied().unwrap_or(0) == 0
            && let Some(c) = visit(m, edges, &mut state, &mut Vec::new())
        {
            return Some(c);
        }
    }
    None
}

#[test]
fn no_crate_has_an_import_circle() {
    let root = selfplan_e2e::root();
    for krate in ["proto", "sim-worker", "island", "coordinator", "tests"] {
        let edges = imports(&root.join(krate).join("src"));
        assert!(
            edges.len() > 1 || krate == "tests",
            "{krate}: no modules read"
        );
        if let Some(c) = cycle(&edges) {
            let names: Vec<String> = c.iter().map(|m| m.join("::")).collect();
            panic!("{krate}: import circle {}", names.join(" -> "));
        }
    }
}

#[test]
fn the_check_sees_a_circle_where_there_is_one() {
    let dir = selfplan_e2e::scratch("house-circle");
    let src = dir.join("src");
    std::fs::create_dir_all(src.join("a")).expect("dirs");
    std::fs::write(src.join("lib.rs"), "pub mod a;\npub mod b;\n").expect("lib");
    std::fs::write(src.join("a/mod.rs"), "pub mod c;\nuse crate::b::B;\n").expect("a");
    std::fs::write(src.join("a/c.rs"), "pub struct C;\n").expect("c");
    std::fs::write(
        src.join("b.rs"),
        "// use crate::a::c::C; (a comment)\npub struct B;\n",
    )
    .expect("b");
    assert_eq!(cycle(&imports(&src)), None, "a comment is no import");
    std::fs::write(src.join("b.rs"), "pub struct B(crate::a::c::C);\n").expect("b");
    assert_eq!(
        cycle(&imports(&src)),
        None,
        "b uses a's child, a uses b: no circle"
    );
    std::fs::write(src.join("a/c.rs"), "pub struct C(super::super::b::B);\n").expect("c");
    assert!(cycle(&imports(&src)).is_some(), "b -> a::c -> b");
    std::fs::write(
        src.join("a/c.rs"),
        "pub struct C;\n#[cfg(test)]\nmod tests {\n    use crate::b::B;\n}\n",
    )
    .expect("c");
    assert_eq!(cycle(&imports(&src)), None, "unit tests are left out");
}
