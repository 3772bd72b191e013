//! `cargo xtask structure`: the size and shape checks of issue 16, run by `scripts/test-all`.
//!
//! - No import cycle between the modules of `server/src/http` (a module uses another by
//!   `super::name`, `crate::http::name` or `use super::{name, ...}`).
//! - No function over 150 lines and no file over 1,000 lines outside tests (`tests/`,
//!   `benches/` and `#[cfg(test)]` modules are not counted).
//!
//! The tree does not meet the size limits yet. `xtask/structure-baseline.txt` lists each
//! function and file over its limit with its size when the check was written: such an entry
//! may shrink or go (the check then says so, to update the baseline), but not grow, and
//! nothing new may pass a limit. Likewise the import cycle the HTTP resources form today
//! (issue 16's redesign breaks it): a cycle may lose modules, no module may join one.
//!
//! The scan is a small lexer, not a parser: it knows comments, strings (raw ones too), char
//! literals and lifetimes, which is enough to match braces in this code base.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

const MAX_FN_LINES: usize = 150;
const MAX_FILE_LINES: usize = 1000;

/// A function or file over its limit: `fn path::name` or `file path`, with its lines.
type Violations = BTreeMap<String, usize>;

/// Source files of the crates' libraries and binaries (no tests, benches or examples).
fn sources(root: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for dir in [
        "kinematics/src",
        "server/src",
        "web/src",
        "xtask/src",
        "fuzz/src",
    ] {
        walk(&root.join(dir), &mut out);
    }
    out.sort();
    out
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            walk(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// What the lexer found in one file.
struct Scan {
    /// (name, first line, last line) of every function with a body.
    functions: Vec<(String, usize, usize)>,
    /// Lines inside `#[cfg(test)]` items.
    test_lines: usize,
    /// Line ranges of `#[cfg(test)]` items.
    test_ranges: Vec<(usize, usize)>,
    lines: usize,
}

/// When a comment, a string or a char literal starts at `i`: the index just after it (lines
/// counted into `line`). A lifetime is not a literal.
fn skip_literal(b: &[char], i: usize, line: &mut usize) -> Option<usize> {
    let ident = |c: char| c.is_alphanumeric() || c == '_';
    let c = b[i];
    let next = b.get(i + 1).copied().unwrap_or('\0');
    let mut j = i;
    if c == '/' && next == '/' {
        while j < b.len() && b[j] != '\n' {
            j += 1;
        }
        return Some(j);
    }
    if c == '/' && next == '*' {
        let mut nest = 1;
        j += 2;
        while j < b.len() && nest > 0 {
            if b[j] == '\n' {
                *line += 1;
            }
            if b[j] == '/' && b.get(j + 1) == Some(&'*') {
                nest += 1;
                j += 1;
            } else if b[j] == '*' && b.get(j + 1) == Some(&'/') {
                nest -= 1;
                j += 1;
            }
            j += 1;
        }
        return Some(j);
    }
    // Raw strings r"..", r#".."#, br#".."#.
    if (c == 'r' || (c == 'b' && next == 'r')) && (i == 0 || !ident(b[i - 1])) {
        j = i + if c == 'b' { 2 } else { 1 };
        let mut hashes = 0;
        while b.get(j) == Some(&'#') {
            hashes += 1;
            j += 1;
        }
        if b.get(j) != Some(&'"') {
            return None;
        }
        j += 1;
        loop {
            match b.get(j) {
                None => return Some(j),
                Some('\n') => *line += 1,
                Some('"') if (1..=hashes).all(|h| b.get(j + h) == Some(&'#')) => {
                    return Some(j + hashes + 1)
                }
                _ => {}
            }
            j += 1;
        }
    }
    if c == '"' {
        j += 1;
        while j < b.len() && b[j] != '"' {
            if b[j] == '\\' {
                j += 1;
            }
            if b.get(j) == Some(&'\n') {
                *line += 1;
            }
            j += 1;
        }
        return Some(j + 1);
    }
    if c == '\'' {
        // A char literal ('x', '\n', '\u{..}'); else a lifetime ('a), skipped as one quote.
        if next == '\\' {
            j += 2;
            while j < b.len() && b[j] != '\'' {
                j += 1;
            }
            return Some(j + 1);
        }
        return Some(if b.get(i + 2) == Some(&'\'') {
            i + 3
        } else {
            i + 1
        });
    }
    None
}

/// The name of the function whose `fn` keyword is at `i`, and the index after the name.
fn fn_name(b: &[char], i: usize) -> Option<(String, usize)> {
    let ident = |c: char| c.is_alphanumeric() || c == '_';
    let keyword = b[i] == 'f'
        && b.get(i + 1) == Some(&'n')
        && (i == 0 || !ident(b[i - 1]))
        && b.get(i + 2).is_some_and(|c| c.is_whitespace());
    if !keyword {
        return None;
    }
    let mut j = i + 2;
    while b.get(j).is_some_and(|c| c.is_whitespace()) {
        j += 1;
    }
    let start = j;
    while b.get(j).is_some_and(|&c| ident(c)) {
        j += 1;
    }
    (j > start).then(|| (b[start..j].iter().collect(), j))
}

fn scan(text: &str) -> Scan {
    let b: Vec<char> = text.chars().collect();
    let (mut i, mut line, mut depth, mut parens) = (0, 1, 0usize, 0i32);
    // (brace depth the body opened at, name, first line) of the functions open now, and a
    // `fn` seen whose body has not opened yet.
    let mut open_fns: Vec<(usize, String, usize)> = Vec::new();
    let mut pending_fn: Option<(String, usize)> = None;
    let mut functions = Vec::new();
    // `#[cfg(test)]` seen, and the test item open now: (depth, first line).
    let mut pending_test = false;
    let mut test_open: Option<(usize, usize)> = None;
    let mut test_ranges = Vec::new();
    while i < b.len() {
        let c = b[i];
        if c == '\n' {
            line += 1;
            i += 1;
            continue;
        }
        if let Some(j) = skip_literal(&b, i, &mut line) {
            i = j;
            continue;
        }
        if c == '#' && text_at(&b, i, "#[cfg(test)]") {
            pending_test = true;
            i += "#[cfg(test)]".len();
            continue;
        }
        if let Some((name, j)) = fn_name(&b, i) {
            pending_fn = Some((name, line));
            parens = 0;
            i = j;
            continue;
        }
        match c {
            '(' | '[' => parens += 1,
            ')' | ']' => parens -= 1,
            // A signature without a body (trait method, extern), or an item that was not a
            // block (`#[cfg(test)] use ...;`).
            ';' if parens == 0 => {
                pending_fn = None;
                pending_test = false;
            }
            '{' => {
                if pending_test && test_open.is_none() {
                    test_open = Some((depth, line));
                }
                pending_test = false;
                if parens == 0 {
                    if let Some((name, first)) = pending_fn.take() {
                        open_fns.push((depth, name, first));
                    }
                }
                depth += 1;
            }
            '}' => {
                depth = depth.saturating_sub(1);
                if open_fns.last().is_some_and(|(d, _, _)| *d == depth) {
                    let (_, name, first) = open_fns.pop().unwrap();
                    functions.push((name, first, line));
                }
                if let Some((d, first)) = test_open.filter(|(d, _)| *d == depth) {
                    test_ranges.push((first, line));
                    test_open = None;
                    let _ = d;
                }
            }
            _ => {}
        }
        i += 1;
    }
    let test_lines = test_ranges.iter().map(|(a, b)| b - a + 1).sum();
    Scan {
        functions,
        test_lines,
        test_ranges,
        lines: line - 1,
    }
}

fn text_at(b: &[char], i: usize, s: &str) -> bool {
    s.chars().enumerate().all(|(k, c)| b.get(i + k) == Some(&c))
}

fn violations(root: &Path) -> Result<Violations> {
    let mut out = Violations::new();
    for path in sources(root) {
        let text = std::fs::read_to_string(&path).with_context(|| path.display().to_string())?;
        let rel = path
            .strip_prefix(root)
            .unwrap_or(&path)
            .display()
            .to_string();
        let s = scan(&text);
        let in_tests = |line: usize| s.test_ranges.iter().any(|(a, b)| (*a..=*b).contains(&line));
        for (name, first, last) in &s.functions {
            let n = last - first + 1;
            if n > MAX_FN_LINES && !in_tests(*first) {
                out.insert(format!("fn {rel}::{name}"), n);
            }
        }
        let n = s.lines.saturating_sub(s.test_lines);
        if n > MAX_FILE_LINES {
            out.insert(format!("file {rel}"), n);
        }
    }
    Ok(out)
}

/// The first path segment of each item after `prefix` (`super::`, `crate::http::`): `name`
/// of `super::name::x`, and each item's of `super::{a, b::c}`.
fn referenced(text: &str, prefix: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let ident = |c: char| c.is_alphanumeric() || c == '_';
    for (at, _) in text.match_indices(prefix) {
        let rest = &text[at + prefix.len()..];
        if let Some(group) = rest.strip_prefix('{') {
            // Items at the group's top level.
            let mut depth = 0;
            let mut item = String::new();
            let mut first_segment = true;
            for c in group.chars() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => break,
                    '}' => depth -= 1,
                    ',' if depth == 0 => {
                        if !item.is_empty() {
                            out.insert(std::mem::take(&mut item));
                        }
                        first_segment = true;
                        continue;
                    }
                    _ => {}
                }
                if depth == 0 && first_segment {
                    if ident(c) {
                        item.push(c);
                    } else if !item.is_empty() {
                        first_segment = false;
                    }
                }
            }
            if !item.is_empty() {
                out.insert(item);
            }
        } else {
            let name: String = rest.chars().take_while(|&c| ident(c)).collect();
            if !name.is_empty() {
                out.insert(name);
            }
        }
    }
    out
}

/// The modules of `server/src/http` each module refers to.
fn http_imports(root: &Path) -> Result<BTreeMap<String, BTreeSet<String>>> {
    let dir = root.join("server/src/http");
    let mut files = Vec::new();
    walk(&dir, &mut files);
    let stem = |p: &PathBuf| {
        p.file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default()
    };
    let names: BTreeSet<String> = files.iter().map(stem).filter(|n| n != "mod").collect();
    let mut graph = BTreeMap::new();
    for p in &files {
        let me = stem(p);
        if me == "mod" {
            continue;
        }
        let text = std::fs::read_to_string(p)?;
        let mut uses = referenced(&text, "super::");
        uses.extend(referenced(&text, "crate::http::"));
        uses.retain(|u| u != &me && names.contains(u));
        graph.insert(me, uses);
    }
    Ok(graph)
}

/// Strongly connected components of more than one module (Tarjan).
fn cycles(graph: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    struct T<'g> {
        g: &'g BTreeMap<String, BTreeSet<String>>,
        index: BTreeMap<&'g str, usize>,
        low: BTreeMap<&'g str, usize>,
        stack: Vec<&'g str>,
        on: BTreeSet<&'g str>,
        next: usize,
        out: Vec<Vec<String>>,
    }
    fn visit<'g>(t: &mut T<'g>, v: &'g str) {
        t.index.insert(v, t.next);
        t.low.insert(v, t.next);
        t.next += 1;
        t.stack.push(v);
        t.on.insert(v);
        if let Some(ws) = t.g.get(v) {
            for w in ws {
                let w = w.as_str();
                if !t.g.contains_key(w) {
                    continue;
                }
                if !t.index.contains_key(w) {
                    visit(t, w);
                    let lw = t.low[w];
                    let lv = t.low[v];
                    t.low.insert(v, lv.min(lw));
                } else if t.on.contains(w) {
                    let iw = t.index[w];
                    let lv = t.low[v];
                    t.low.insert(v, lv.min(iw));
                }
            }
        }
        if t.low[v] == t.index[v] {
            let mut comp = Vec::new();
            while let Some(w) = t.stack.pop() {
                t.on.remove(w);
                comp.push(w.to_string());
                if w == v {
                    break;
                }
            }
            if comp.len() > 1 {
                comp.sort();
                t.out.push(comp);
            }
        }
    }
    let mut t = T {
        g: graph,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on: BTreeSet::new(),
        next: 0,
        out: Vec::new(),
    };
    for v in graph.keys() {
        if !t.index.contains_key(v.as_str()) {
            visit(&mut t, v.as_str());
        }
    }
    t.out
}

/// The baseline: sizes by entry, and the import cycles (each a set of modules).
fn read_baseline(path: &Path) -> Result<(Violations, Vec<BTreeSet<String>>)> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let mut sizes = Violations::new();
    let mut cycles = Vec::new();
    for (k, l) in text.lines().enumerate() {
        let l = l.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        if let Some(list) = l.strip_prefix("cycle ") {
            cycles.push(list.split_whitespace().map(String::from).collect());
            continue;
        }
        let (n, what) = l
            .split_once(' ')
            .with_context(|| format!("{}:{}: 'LINES fn|file PATH'", path.display(), k + 1))?;
        let n = n
            .parse()
            .with_context(|| format!("{}:{}", path.display(), k + 1))?;
        sizes.insert(what.trim().to_string(), n);
    }
    Ok((sizes, cycles))
}

/// Runs the checks; `update` rewrites the baseline to today's tree.
pub fn run(root: &Path, update: bool) -> Result<bool> {
    let baseline_path = root.join("xtask/structure-baseline.txt");
    let now = violations(root)?;
    let graph = http_imports(root)?;
    let now_cycles = cycles(&graph);
    if update {
        let mut text = String::from(
            "# Functions over 150 lines and files over 1,000 lines outside tests, and the import\n\
             # cycles of server/src/http (issue 16): each may shrink or go, none may grow,\n\
             # nothing may be added. `cargo xtask structure --update` rewrites this list.\n",
        );
        for (what, n) in &now {
            text.push_str(&format!("{n} {what}\n"));
        }
        for c in &now_cycles {
            text.push_str(&format!("cycle {}\n", c.join(" ")));
        }
        std::fs::write(&baseline_path, text)?;
    }
    let (baseline, baseline_cycles) = read_baseline(&baseline_path)?;
    let mut ok = true;
    for (what, n) in &now {
        match baseline.get(what) {
            None => {
                ok = false;
                println!(
                    "NEW    {what}: {n} lines (limit {})",
                    if what.starts_with("fn") {
                        MAX_FN_LINES
                    } else {
                        MAX_FILE_LINES
                    }
                );
            }
            Some(b) if n > b => {
                ok = false;
                println!("GREW   {what}: {n} lines, {b} in the baseline");
            }
            Some(b) if n < b => {
                println!("shrank {what}: {n} lines, {b} in the baseline (update it)")
            }
            _ => {}
        }
    }
    for what in baseline.keys().filter(|w| !now.contains_key(*w)) {
        println!("gone   {what}: within the limit now (update the baseline)");
    }
    for c in &now_cycles {
        let set: BTreeSet<String> = c.iter().cloned().collect();
        match baseline_cycles.iter().find(|b| set.is_subset(b)) {
            Some(b) if set.len() < b.len() => println!(
                "shrank cycle of server/src/http: {} ({} modules, {} in the baseline)",
                c.join(" "),
                set.len(),
                b.len()
            ),
            Some(_) => {}
            None => {
                ok = false;
                println!("CYCLE  server/src/http: {}", c.join(" "));
            }
        }
    }
    println!(
        "structure: {} over a limit ({} in the baseline), {} http modules scanned",
        now.len(),
        baseline.len(),
        graph.len()
    );
    Ok(ok)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn functions_are_measured_past_strings_comments_and_chars() {
        let text = "fn a() {\n    let s = \"}\";\n    let c = '}';\n    // }\n    let r = r#\"}\"#;\n}\n\nfn b<'x>(v: &'x str) -> &'x str {\n    v\n}\n\ntrait T {\n    fn c(&self);\n}\n\n#[cfg(test)]\nmod tests {\n    fn d() {}\n}\n";
        let s = scan(text);
        let names: Vec<(&str, usize, usize)> = s
            .functions
            .iter()
            .map(|(n, a, b)| (n.as_str(), *a, *b))
            .collect();
        assert_eq!(names, [("a", 1, 6), ("b", 8, 10), ("d", 18, 18)]);
        assert_eq!(s.test_ranges, [(17, 19)]);
        assert_eq!(s.test_lines, 3);
    }

    #[test]
    fn references_are_read_from_paths_and_groups() {
        let r = referenced(
            "use super::error::{ApiPath, ErrorBody};\nuse super::{db, ApiError, kinds::{a, b}};\nlet x = super::jobs::f();",
            "super::",
        );
        let want: BTreeSet<String> = ["error", "db", "ApiError", "kinds", "jobs"]
            .map(String::from)
            .into();
        assert_eq!(r, want);
    }

    #[test]
    fn a_cycle_is_found_and_a_chain_is_not() {
        let g = |edges: &[(&str, &str)]| {
            let mut m: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
            for (a, b) in edges {
                m.entry(a.to_string()).or_default().insert(b.to_string());
                m.entry(b.to_string()).or_default();
            }
            m
        };
        assert!(cycles(&g(&[("a", "b"), ("b", "c")])).is_empty());
        assert_eq!(
            cycles(&g(&[("a", "b"), ("b", "c"), ("c", "a"), ("c", "d")])),
            [vec!["a", "b", "c"]]
        );
    }
}
