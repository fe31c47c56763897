//! Architecture rules of `gainsched-codegen`, checked on the source text so
//! that they keep holding while code is moved around.
//!
//! * `top_level_modules_form_no_cycle_and_respect_the_layers`: the top-level
//!   modules of `src/` (`src/foo.rs` and everything under `src/foo/` make up
//!   `foo`) are stacked in the layers of [`LAYERS`], from the bottom:
//!   the shared kernels `rng`, `linalg` and `limits`, which everything may
//!   use; the description of the problem, `model` and then `spec`; the
//!   pipeline in the order the data flows through it, `trim` -> `linearize`
//!   -> `design` -> `grid` -> `emit` -> `generate`; and on top the consumers
//!   of generated controllers, `sim` and then `report`. A module may use only
//!   modules of strictly lower layers, so the dependency graph has no cycle
//!   and each module can be read, tested and replaced knowing only what is
//!   below it. Cycles are also reported on their own, with every edge on
//!   them, because they are the first thing to break. Every module of `src/`
//!   must be placed in [`LAYERS`] and every entry of it must exist, so that
//!   the list stays a true picture of the crate.
//! * `sibling_modules_form_no_cycle`: inside every folder, at any depth, the
//!   submodules (say `design::riccati` and `design::lqr`) use each other
//!   without a cycle, for the same reasons one level down.
//! * `no_hand_written_source_file_is_over_800_lines`: no file of
//!   `codegen/src` or `runtime/src` is over [`MAX_LINES`] lines, tests
//!   (`tests.rs` files and `tests/` folders) excepted: a longer file is a
//!   module asking to be split.
//!
//! References are found by tokenizing every file with `proc_macro2`, which
//! drops comments and turns doc comments into `#[doc = "..."]` attributes:
//! only identifiers and punctuation are looked at, so doc comments and string
//! literals never count. Every path that starts with `crate::`, `super::` or
//! `self::` is resolved to an absolute path, with `use` groups
//! (`crate::{a, b::c}`) expanded and inline `mod name { .. }` blocks followed.
//! Paths count wherever they appear, `#[cfg(test)]` code included: a test
//! that reaches into a higher layer is a dependency too. `$crate` paths (in
//! macros) are ignored, and so are uses that do not name the module, through
//! a glob import or a re-export (a path to a re-export is a use of the module
//! that re-exports it).
//!
//! The command-line interface is a separate crate on top of the library and
//! is not checked here; nor is the binary of this package (`src/main.rs`, the
//! modules it declares and `src/bin/`), if there is one.

use proc_macro2::{Delimiter, Spacing, TokenStream, TokenTree};
use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::fs;
use std::path::{Path, PathBuf};
use std::str::FromStr;

/// The top-level modules of `src/`, from the bottom layer to the top one. A
/// module may use only modules of strictly lower layers: the modules of one
/// inner slice share a layer and may not use each other.
const LAYERS: &[&[&str]] = &[
    &["rng"],
    &["linalg"],
    &["limits"],
    &["model"],
    &["spec"],
    &["trim"],
    &["linearize"],
    &["design"],
    &["grid"],
    &["emit"],
    &["generate"],
    &["sim"],
    &["report"],
];

/// The most lines a hand-written source file may have.
const MAX_LINES: usize = 800;

/// A module's path from the crate root (empty for the root).
type ModPath = Vec<String>;

/// Module dependencies: `(from, to)` with the files that make the edge.
type Edges = BTreeMap<(String, String), BTreeSet<String>>;

#[test]
fn top_level_modules_form_no_cycle_and_respect_the_layers() {
    let krate = load_crate(&codegen_dir().join("src"));
    let edges = krate.edges(|depth| depth == 0);
    let mut failures = krate.errors.clone();
    failures.extend(describe_cycles("top-level modules", &edges));
    failures.extend(layer_violations(&krate.top_level, &edges));
    assert!(
        failures.is_empty(),
        "{} architecture violation(s) in gainsched-codegen's top-level modules \
         (the rules are in the doc comment of codegen/tests/architecture.rs):\n\n{}",
        failures.len(),
        failures.join("\n\n")
    );
}

#[test]
fn sibling_modules_form_no_cycle() {
    let krate = load_crate(&codegen_dir().join("src"));
    let edges = krate.edges(|depth| depth > 0);
    let mut failures = krate.errors.clone();
    failures.extend(describe_cycles("sibling modules", &edges));
    assert!(
        failures.is_empty(),
        "{} cycle(s) among sibling submodules of gainsched-codegen:\n\n{}",
        failures.len(),
        failures.join("\n\n")
    );
}

#[test]
fn no_hand_written_source_file_is_over_800_lines() {
    let codegen = codegen_dir();
    let roots = [
        (codegen.join("src"), "codegen/src"),
        (codegen.join("../runtime/src"), "runtime/src"),
    ];
    let mut offenders = Vec::new();
    for (root, label) in &roots {
        assert!(
            root.is_dir(),
            "{} is not a directory: this test expects the runtime crate next to codegen",
            root.display()
        );
        for file in rs_files(root) {
            let relative = relative_display(root, &file);
            if is_test_file(&relative) {
                continue;
            }
            let lines = read(&file).lines().count();
            if lines > MAX_LINES {
                offenders.push(format!("    {label}/{relative}: {lines} lines"));
            }
        }
    }
    assert!(
        offenders.is_empty(),
        "{} source file(s) over {MAX_LINES} lines:\n{}\n\
         split each into smaller modules (a folder `name/` with `name/mod.rs` and submodules), \
         or move its tests into a `tests.rs` next to it (tests are not counted)",
        offenders.len(),
        offenders.join("\n")
    );
}

/// The codegen crate's manifest directory.
fn codegen_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Whether a file (its path relative to a `src/`, with `/`) holds tests.
fn is_test_file(relative: &str) -> bool {
    let mut parts: Vec<&str> = relative.split('/').collect();
    let name = parts.pop().unwrap_or_default();
    name == "tests.rs" || parts.contains(&"tests")
}

/// Every `.rs` file under `dir`, sorted.
fn rs_files(dir: &Path) -> Vec<PathBuf> {
    let mut files = Vec::new();
    let entries =
        fs::read_dir(dir).unwrap_or_else(|error| panic!("cannot list {}: {error}", dir.display()));
    for entry in entries {
        let path = entry
            .unwrap_or_else(|error| panic!("cannot list {}: {error}", dir.display()))
            .path();
        if path.is_dir() {
            files.extend(rs_files(&path));
        } else if path.extension().is_some_and(|extension| extension == "rs") {
            files.push(path);
        }
    }
    files.sort();
    files
}

fn read(file: &Path) -> String {
    fs::read_to_string(file)
        .unwrap_or_else(|error| panic!("cannot read {}: {error}", file.display()))
}

/// `file`'s path relative to `root`, with `/` between its parts.
fn relative_display(root: &Path, file: &Path) -> String {
    let relative = file.strip_prefix(root).unwrap_or(file);
    let parts: Vec<String> = relative
        .components()
        .map(|part| part.as_os_str().to_string_lossy().into_owned())
        .collect();
    parts.join("/")
}

/// The module a file of `src/` defines, from its path relative to `src/`
/// (`design/mpc/admm.rs` is `design::mpc::admm`, `design/mod.rs` is
/// `design`, `lib.rs` the root).
fn module_of(relative: &str) -> ModPath {
    let mut parts: Vec<String> = relative.split('/').map(str::to_owned).collect();
    if let Some(last) = parts.last_mut() {
        *last = last.trim_end_matches(".rs").to_owned();
    }
    if parts == ["lib"] || parts.last().is_some_and(|last| last == "mod") {
        parts.pop();
    }
    parts
}

fn display(module: &[String]) -> String {
    if module.is_empty() {
        "crate".to_owned()
    } else {
        module.join("::")
    }
}

/// A path named in a module, resolved to an absolute path from the root.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Reference {
    /// The module the path is written in (inline `mod` blocks included).
    from: ModPath,
    /// The path, from the crate root.
    to: ModPath,
}

/// What one source file names.
#[derive(Debug, Default)]
struct Parsed {
    references: Vec<Reference>,
    /// The modules declared inline, `mod name { .. }`.
    inline_modules: Vec<ModPath>,
}

/// Tokenizes `source`, the text of `module`, and finds its references.
fn parse_source(source: &str, module: &[String]) -> Result<Parsed, String> {
    let stream = TokenStream::from_str(source).map_err(|error| error.to_string())?;
    let mut parsed = Parsed::default();
    scan(stream, module, &mut parsed);
    Ok(parsed)
}

/// Finds the paths of `stream`, written in `module`, recursing into groups.
fn scan(stream: TokenStream, module: &[String], parsed: &mut Parsed) {
    let tokens: Vec<TokenTree> = stream.into_iter().collect();
    let mut i = 0;
    while i < tokens.len() {
        match &tokens[i] {
            TokenTree::Ident(ident) => {
                let word = ident.to_string();
                let starts_path = matches!(word.as_str(), "crate" | "super" | "self")
                    && is_path_separator(&tokens, i + 1)
                    && !continues_path(&tokens, i);
                if starts_path {
                    let mut paths = Vec::new();
                    i = walk(&tokens, i, module.to_vec(), &mut paths);
                    parsed
                        .references
                        .extend(paths.into_iter().map(|to| Reference {
                            from: module.to_vec(),
                            to,
                        }));
                    continue;
                }
                if word == "mod" {
                    if let (Some(TokenTree::Ident(name)), Some(TokenTree::Group(body))) =
                        (tokens.get(i + 1), tokens.get(i + 2))
                    {
                        if body.delimiter() == Delimiter::Brace {
                            let mut inner = module.to_vec();
                            inner.push(ident_name(name));
                            parsed.inline_modules.push(inner.clone());
                            scan(body.stream(), &inner, parsed);
                            i += 3;
                            continue;
                        }
                    }
                }
                i += 1;
            }
            TokenTree::Group(group) => {
                scan(group.stream(), module, parsed);
                i += 1;
            }
            TokenTree::Punct(_) | TokenTree::Literal(_) => i += 1,
        }
    }
}

/// Follows the path whose next segment is `tokens[start]`, with `path` the
/// (absolute) path so far, and pushes what it names to `out` (a `use` group
/// names several). Returns the index of the first token after the path.
fn walk(tokens: &[TokenTree], start: usize, mut path: ModPath, out: &mut Vec<ModPath>) -> usize {
    let mut i = start;
    loop {
        match tokens.get(i) {
            Some(TokenTree::Ident(ident)) => {
                match ident.to_string().as_str() {
                    "crate" => path.clear(),
                    "super" => {
                        if path.pop().is_none() {
                            return i + 1; // above the root: names nothing
                        }
                    }
                    "self" => {}
                    _ => path.push(ident_name(ident)),
                }
                i += 1;
                if is_path_separator(tokens, i) {
                    i += 2;
                } else {
                    out.push(path);
                    return i;
                }
            }
            Some(TokenTree::Group(group)) if group.delimiter() == Delimiter::Brace => {
                for item in split_at_commas(group.stream()) {
                    walk(&item, 0, path.clone(), out);
                }
                return i + 1;
            }
            // `*`, generic arguments `::<`, or the end
            _ => {
                out.push(path);
                return i;
            }
        }
    }
}

/// The non-empty comma-separated items of a `use` group.
fn split_at_commas(stream: TokenStream) -> Vec<Vec<TokenTree>> {
    let mut items = vec![Vec::new()];
    for token in stream {
        match &token {
            TokenTree::Punct(punct) if punct.as_char() == ',' => items.push(Vec::new()),
            _ => items.last_mut().expect("starts with one item").push(token),
        }
    }
    items.retain(|item| !item.is_empty());
    items
}

/// Whether `tokens[i..]` starts with `::`.
fn is_path_separator(tokens: &[TokenTree], i: usize) -> bool {
    let (Some(TokenTree::Punct(first)), Some(TokenTree::Punct(second))) =
        (tokens.get(i), tokens.get(i + 1))
    else {
        return false;
    };
    first.as_char() == ':' && first.spacing() == Spacing::Joint && second.as_char() == ':'
}

/// Whether `tokens[i]` is not the start of a path: it follows `$` (as in
/// `$crate`) or `::`.
fn continues_path(tokens: &[TokenTree], i: usize) -> bool {
    let after_dollar =
        i >= 1 && matches!(&tokens[i - 1], TokenTree::Punct(punct) if punct.as_char() == '$');
    after_dollar || (i >= 2 && is_path_separator(tokens, i - 2))
}

/// An identifier without its raw prefix (`r#type` is `type`).
fn ident_name(ident: &proc_macro2::Ident) -> String {
    let name = ident.to_string();
    name.strip_prefix("r#").map(str::to_owned).unwrap_or(name)
}

/// The modules declared by a binary's root, `mod name;`, whose files belong
/// to the binary and not to the library.
fn declared_modules(source: &str) -> Result<Vec<String>, String> {
    let tokens: Vec<TokenTree> = TokenStream::from_str(source)
        .map_err(|error| error.to_string())?
        .into_iter()
        .collect();
    Ok(tokens
        .windows(3)
        .filter_map(|window| match window {
            [TokenTree::Ident(keyword), TokenTree::Ident(name), TokenTree::Punct(semicolon)]
                if keyword == "mod" && semicolon.as_char() == ';' =>
            {
                Some(ident_name(name))
            }
            _ => None,
        })
        .collect())
}

/// The edge between two sibling modules that `reference` makes, if any, and
/// the depth of the siblings (0 for top-level modules). A path to a module's
/// own descendant or ancestor, or to an item that is not a module, makes none.
fn sibling_edge(
    reference: &Reference,
    modules: &BTreeSet<ModPath>,
) -> Option<(ModPath, ModPath, usize)> {
    let (from, to) = (&reference.from, &reference.to);
    let depth = from.iter().zip(to).take_while(|(a, b)| a == b).count();
    if depth >= from.len() || depth >= to.len() {
        return None;
    }
    let target = to[..=depth].to_vec();
    modules
        .contains(&target)
        .then(|| (from[..=depth].to_vec(), target, depth))
}

/// The library's source files, as far as the architecture rules see them.
struct Crate {
    /// The top-level modules with their files (relative to the crate).
    top_level: BTreeMap<String, BTreeSet<String>>,
    /// Every module: of a file, an inline `mod` block, or a folder.
    modules: BTreeSet<ModPath>,
    /// Every reference, with the file it is in.
    references: Vec<(Reference, String)>,
    /// Files that could not be tokenized.
    errors: Vec<String>,
}

impl Crate {
    /// The edges between sibling modules whose depth passes `keep`.
    fn edges(&self, keep: impl Fn(usize) -> bool) -> Edges {
        let mut edges = Edges::new();
        for (reference, file) in &self.references {
            if let Some((from, to, depth)) = sibling_edge(reference, &self.modules) {
                if keep(depth) {
                    edges
                        .entry((display(&from), display(&to)))
                        .or_default()
                        .insert(file.clone());
                }
            }
        }
        edges
    }
}

/// Reads and tokenizes the library's files in `src`.
fn load_crate(src: &Path) -> Crate {
    let mut krate = Crate {
        top_level: BTreeMap::new(),
        modules: BTreeSet::new(),
        references: Vec::new(),
        errors: Vec::new(),
    };
    let main = src.join("main.rs");
    let binary_modules = if main.is_file() {
        declared_modules(&read(&main)).unwrap_or_else(|error| {
            krate.errors.push(format!(
                "src/main.rs does not tokenize ({error}): fix its syntax"
            ));
            Vec::new()
        })
    } else {
        Vec::new()
    };
    for file in rs_files(src) {
        let relative = relative_display(src, &file);
        let module = module_of(&relative);
        let skipped = module.is_empty() // lib.rs
            || relative == "main.rs"
            || relative.starts_with("bin/")
            || binary_modules.contains(&module[0]);
        if skipped {
            continue;
        }
        let shown = format!("src/{relative}");
        krate
            .top_level
            .entry(module[0].clone())
            .or_default()
            .insert(shown.clone());
        for length in 1..=module.len() {
            krate.modules.insert(module[..length].to_vec());
        }
        match parse_source(&read(&file), &module) {
            Ok(parsed) => {
                krate.modules.extend(parsed.inline_modules);
                let references = parsed.references.into_iter();
                krate
                    .references
                    .extend(references.map(|reference| (reference, shown.clone())));
            }
            Err(error) => krate.errors.push(format!(
                "{shown} does not tokenize ({error}): fix its syntax, \
                 the checker cannot see its references"
            )),
        }
    }
    krate
}

/// The strongly connected components of more than one module, each sorted.
fn cycles(edges: &Edges) -> Vec<Vec<String>> {
    let mut next: BTreeMap<&str, Vec<&str>> = BTreeMap::new();
    for (from, to) in edges.keys() {
        next.entry(from).or_default().push(to);
        next.entry(to).or_default();
    }
    let reachable: BTreeMap<&str, BTreeSet<&str>> = next
        .keys()
        .map(|&start| {
            let mut seen = BTreeSet::new();
            let mut stack = vec![start];
            while let Some(node) = stack.pop() {
                for &to in &next[node] {
                    if seen.insert(to) {
                        stack.push(to);
                    }
                }
            }
            (start, seen)
        })
        .collect();
    let mut placed: BTreeSet<&str> = BTreeSet::new();
    let mut components = Vec::new();
    for (&node, reach) in &reachable {
        if placed.contains(node) {
            continue;
        }
        // the modules on a cycle through `node`, `node` among them if any
        let component: Vec<&str> = reach
            .iter()
            .copied()
            .filter(|other| reachable[other].contains(node))
            .collect();
        placed.extend(&component);
        if component.len() > 1 {
            components.push(component.into_iter().map(str::to_owned).collect());
        }
    }
    components
}

/// `a -> b (in src/x.rs, src/y.rs)`.
fn describe_edge(from: &str, to: &str, files: &BTreeSet<String>) -> String {
    let files: Vec<&str> = files.iter().map(String::as_str).collect();
    format!("{from} -> {to} (in {})", files.join(", "))
}

/// One message for each cycle of `edges`, listing the edges on it.
fn describe_cycles(what: &str, edges: &Edges) -> Vec<String> {
    cycles(edges)
        .into_iter()
        .map(|component| {
            let mut message = format!(
                "cycle among {what} {{{}}}; the shortest cycle through each edge:",
                component.join(", ")
            );
            for cycle in shortest_cycles(&component, edges) {
                message.push_str("\n    ");
                message.push_str(&cycle);
            }
            message.push_str("\n  made of these edges:");
            for ((from, to), files) in edges {
                if component.contains(from) && component.contains(to) {
                    message.push_str("\n    ");
                    message.push_str(&describe_edge(from, to, files));
                }
            }
            message.push_str(
                "\n  break it: move what the lower module needs from the higher one down \
                 (into the lower module or a module below both), or pass it in from above",
            );
            message
        })
        .collect()
}

/// The shortest cycle through each edge between the modules of `component`
/// (a strongly connected component of `edges`), each once, as `a -> b -> a`.
fn shortest_cycles(component: &[String], edges: &Edges) -> Vec<String> {
    let inside: Vec<(&str, &str)> = edges
        .keys()
        .filter(|(from, to)| component.contains(from) && component.contains(to))
        .map(|(from, to)| (from.as_str(), to.as_str()))
        .collect();
    let mut found = BTreeSet::new();
    for &(from, to) in &inside {
        // breadth first from `to` back to `from`
        let mut previous: BTreeMap<&str, &str> = BTreeMap::new();
        let mut queue = VecDeque::from([to]);
        while let Some(node) = queue.pop_front() {
            if node == from {
                break;
            }
            for &(a, b) in &inside {
                if a == node && b != to && !previous.contains_key(b) {
                    previous.insert(b, a);
                    queue.push_back(b);
                }
            }
        }
        let mut cycle = vec![from];
        while let Some(&node) = previous.get(cycle[cycle.len() - 1]) {
            cycle.push(node);
        }
        // `cycle` is `from` back to `to`: turn it around and start it at its first module
        cycle.reverse();
        cycle.rotate_right(1);
        let start = (0..cycle.len())
            .min_by_key(|&i| cycle[i])
            .unwrap_or_default();
        cycle.rotate_left(start);
        found.insert((cycle.len(), cycle));
    }
    found
        .into_iter()
        .map(|(_, cycle)| format!("{} -> {}", cycle.join(" -> "), cycle[0]))
        .collect()
}

/// The failures of `top_level` and `edges` against [`LAYERS`].
fn layer_violations(top_level: &BTreeMap<String, BTreeSet<String>>, edges: &Edges) -> Vec<String> {
    let mut failures = Vec::new();
    let mut layer_of: BTreeMap<&str, usize> = BTreeMap::new();
    for (layer, modules) in LAYERS.iter().enumerate() {
        for &module in *modules {
            if layer_of.insert(module, layer + 1).is_some() {
                failures.push(format!(
                    "LAYERS lists `{module}` twice: keep it in one layer only"
                ));
            }
        }
    }
    for (module, files) in top_level {
        if !layer_of.contains_key(module.as_str()) {
            let first = files.iter().next().map(String::as_str).unwrap_or_default();
            failures.push(format!(
                "module `{module}` ({first}) is not placed in LAYERS: add it to the layer \
                 it belongs to (above every module it uses, below every module that uses it)"
            ));
        }
    }
    for &module in layer_of.keys() {
        if !top_level.contains_key(module) {
            failures.push(format!(
                "LAYERS lists `{module}`, but src has no module `{module}` \
                 (no src/{module}.rs or src/{module}/): remove it from LAYERS, \
                 or rename it there to the module that replaced it"
            ));
        }
    }
    let members = |layer: usize| LAYERS[layer - 1].join(", ");
    for ((from, to), files) in edges {
        let (Some(&from_layer), Some(&to_layer)) =
            (layer_of.get(from.as_str()), layer_of.get(to.as_str()))
        else {
            continue; // an unplaced module, reported above
        };
        let edge = describe_edge(from, to, files);
        if to_layer == from_layer {
            failures.push(format!(
                "{edge}: `{from}` and `{to}` are both in layer {from_layer} ({}), \
                 and modules of one layer may not use each other: \
                 move what `{from}` needs into a lower layer",
                members(from_layer)
            ));
        } else if to_layer > from_layer {
            failures.push(format!(
                "{edge}: `{from}` is in layer {from_layer} ({}) \
                 but `{to}` is in layer {to_layer} ({}) above it; \
                 a module may use only modules of strictly lower layers: \
                 move what `{from}` needs out of `{to}` into a lower layer (or into `{from}`)",
                members(from_layer),
                members(to_layer)
            ));
        }
    }
    failures
}

/// Tests of the checker itself.
mod checker {
    use super::*;

    fn path(module: &str) -> ModPath {
        module
            .split("::")
            .filter(|part| !part.is_empty())
            .map(str::to_owned)
            .collect()
    }

    /// The references of `source`, written in `module`, as `from => to`.
    fn references(source: &str, module: &str) -> Vec<String> {
        parse_source(source, &path(module))
            .expect("tokenizes")
            .references
            .iter()
            .map(|reference| format!("{} => {}", display(&reference.from), display(&reference.to)))
            .collect()
    }

    fn modules(list: &[&str]) -> BTreeSet<ModPath> {
        list.iter().map(|module| path(module)).collect()
    }

    fn edges(list: &[(&str, &str)]) -> Edges {
        list.iter()
            .map(|&(from, to)| {
                (
                    (from.to_owned(), to.to_owned()),
                    BTreeSet::from(["src/x.rs".to_owned()]),
                )
            })
            .collect()
    }

    #[test]
    fn a_use_group_names_each_of_its_items() {
        assert_eq!(
            references("use crate::{a, b::c, self};", "x"),
            ["x => a", "x => b::c", "x => crate"]
        );
        assert_eq!(
            references(
                "use crate::design::{riccati::{self, Solution}, lqr as l,};",
                "sim"
            ),
            [
                "sim => design::riccati",
                "sim => design::riccati::Solution",
                "sim => design::lqr"
            ]
        );
    }

    #[test]
    fn paths_in_expressions_and_types_count() {
        assert_eq!(
            references(
                "fn f(x: crate::a::T) -> u8 { crate::b::g::<u8>(x); super::c::h() }",
                "m::n"
            ),
            ["m::n => a::T", "m::n => b::g", "m::n => m::c::h"]
        );
    }

    #[test]
    fn super_chains_climb_one_module_each() {
        assert_eq!(
            references(
                "use super::super::super::linearize::x;",
                "design::mpc::admm"
            ),
            ["design::mpc::admm => linearize::x"]
        );
        assert_eq!(
            references("use super::super::riccati::y;", "design::mpc::admm"),
            ["design::mpc::admm => design::riccati::y"]
        );
        // `super` above the root names nothing
        assert!(references("use super::super::z;", "top").is_empty());
    }

    #[test]
    fn self_paths_name_children() {
        assert_eq!(
            references("pub use self::lqr::design_at;", "design"),
            ["design => design::lqr::design_at"]
        );
    }

    #[test]
    fn inline_modules_are_followed() {
        let source =
            "fn f() {} #[cfg(test)] mod tests { use super::*; use super::super::doubling::X; }";
        let parsed = parse_source(source, &path("design::riccati")).expect("tokenizes");
        assert_eq!(parsed.inline_modules, [path("design::riccati::tests")]);
        assert_eq!(
            references(source, "design::riccati"),
            [
                "design::riccati::tests => design::riccati",
                "design::riccati::tests => design::doubling::X"
            ]
        );
    }

    #[test]
    fn comments_strings_visibilities_and_dollar_crate_do_not_count() {
        let source = r##"
            //! The crate root is crate::zzz.
            /// Uses `crate::zzz::f`.
            // crate::zzz
            /* crate::zzz */
            #[doc = "crate::zzz"]
            pub(crate) fn f() -> &'static str {
                let _ = r#"crate::yyy"#;
                "crate::yyy"
            }
            pub(super) struct S;
            pub(in crate) struct T;
            macro_rules! m { () => { $crate::www::g() }; }
        "##;
        assert_eq!(references(source, "m"), Vec::<String>::new());
    }

    #[test]
    fn a_file_that_does_not_tokenize_is_an_error() {
        assert!(parse_source("fn f( {", &path("m")).is_err());
    }

    #[test]
    fn edges_join_siblings_and_only_modules() {
        let known = modules(&[
            "a",
            "b",
            "design",
            "design::mpc",
            "design::mpc::admm",
            "design::riccati",
        ]);
        let edge = |from: &str, to: &str| {
            sibling_edge(
                &Reference {
                    from: path(from),
                    to: path(to),
                },
                &known,
            )
            .map(|(from, to, depth)| format!("{} -> {} at {depth}", display(&from), display(&to)))
        };
        assert_eq!(edge("a", "b::f").as_deref(), Some("a -> b at 0"));
        assert_eq!(
            edge("design::mpc::admm", "a").as_deref(),
            Some("design -> a at 0")
        );
        assert_eq!(
            edge("design::mpc::admm", "design::riccati::solve").as_deref(),
            Some("design::mpc -> design::riccati at 1")
        );
        // to an ancestor, to a descendant, to oneself, to an item that is not a module
        assert_eq!(edge("design::mpc::admm", "design::TimeDomain"), None);
        assert_eq!(edge("design::mpc::admm", "design::mpc"), None);
        assert_eq!(edge("design", "design::mpc::admm"), None);
        assert_eq!(edge("a", "a::g"), None);
        assert_eq!(edge("a", "Error"), None);
    }

    #[test]
    fn cycles_are_the_components_of_more_than_one_module() {
        assert!(cycles(&edges(&[("a", "b"), ("b", "c"), ("a", "c")])).is_empty());
        assert_eq!(
            cycles(&edges(&[
                ("a", "b"),
                ("b", "c"),
                ("c", "a"),
                ("c", "d"),
                ("d", "e"),
                ("e", "d")
            ])),
            [vec!["a", "b", "c"], vec!["d", "e"]]
        );
        let message = describe_cycles("modules", &edges(&[("a", "b"), ("b", "a"), ("b", "c")]));
        assert_eq!(message.len(), 1);
        assert!(
            message[0].contains("a -> b (in src/x.rs)"),
            "{}",
            message[0]
        );
        assert!(
            message[0].contains("b -> a (in src/x.rs)"),
            "{}",
            message[0]
        );
        assert!(!message[0].contains("b -> c"), "{}", message[0]);
    }

    #[test]
    fn layers_allow_only_edges_down() {
        let mut top_level: BTreeMap<String, BTreeSet<String>> = LAYERS
            .iter()
            .flat_map(|layer| layer.iter())
            .filter(|&&module| module != "grid")
            .map(|&module| {
                (
                    module.to_owned(),
                    BTreeSet::from([format!("src/{module}.rs")]),
                )
            })
            .collect();
        top_level.insert(
            "extra".to_owned(),
            BTreeSet::from(["src/extra/mod.rs".to_owned()]),
        );
        let failures = layer_violations(
            &top_level,
            &edges(&[("linalg", "rng"), ("rng", "linalg"), ("extra", "sim")]),
        );
        assert_eq!(failures.len(), 3, "{failures:#?}");
        assert!(failures[0].starts_with("module `extra` (src/extra/mod.rs) is not placed"));
        assert!(failures[1].starts_with("LAYERS lists `grid`, but src has no module"));
        assert!(failures[2].starts_with("rng -> linalg (in src/x.rs): `rng` is in layer 1"));
    }

    #[test]
    fn file_paths_map_to_modules() {
        assert_eq!(module_of("design/mpc/admm.rs"), path("design::mpc::admm"));
        assert_eq!(module_of("design/mpc/mod.rs"), path("design::mpc"));
        assert_eq!(module_of("trim.rs"), path("trim"));
        assert_eq!(module_of("lib.rs"), path(""));
        assert!(is_test_file("sim/plot/tests.rs"));
        assert!(is_test_file("design/tests/big.rs"));
        assert!(!is_test_file("design/riccati/mod.rs"));
    }

    #[test]
    fn a_binary_root_declares_its_modules() {
        assert_eq!(
            declared_modules("mod cli_mpc; pub mod cli_sim; mod inline { } fn main() {}")
                .expect("tokenizes"),
            ["cli_mpc", "cli_sim"]
        );
    }
}
