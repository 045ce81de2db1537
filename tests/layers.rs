//! Imports point down the layers (issue 22). docs/ARCHITECTURE.md's "Layers" list names the
//! crate's modules from the bottom up; a module may use only those listed before it (and
//! itself). This test reads every `crate::`, `super::` and `self::` path in `src/` (test code
//! left out: an item under `#[cfg(test)]`, and the files of a `#[cfg(test)] mod x;`), places
//! each file and each path at the longest module of the list it lies in, and fails on a path
//! that points up, naming the file, the line and the rule it breaks. A file in no listed module
//! fails too: a new module is given its place in the list.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The list, in order from the bottom: the first `` `a::b` `` of each numbered line under the
/// heading "## Layers".
fn layers(doc: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut inside = false;
    for line in doc.lines() {
        if line.starts_with("## ") {
            inside = line.trim() == "## Layers";
            continue;
        }
        let t = line.trim_start();
        let numbered = t
            .split_once(". ")
            .is_some_and(|(n, _)| n.parse::<u32>().is_ok());
        if inside && numbered {
            let name = t
                .split('`')
                .nth(1)
                .expect("a numbered line names its module in ``");
            out.push(name.to_string());
        }
    }
    out
}

/// Comments, strings and char literals blanked (kept as spaces, so lines keep their numbers).
fn code_only(src: &str) -> String {
    let b = src.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    let blank = |out: &mut Vec<u8>, c: u8| out.push(if c == b'\n' { b'\n' } else { b' ' });
    while i < b.len() {
        let c = b[i];
        if c == b'/' && b.get(i + 1) == Some(&b'/') {
            while i < b.len() && b[i] != b'\n' {
                blank(&mut out, b[i]);
                i += 1;
            }
        } else if c == b'/' && b.get(i + 1) == Some(&b'*') {
            while i < b.len() && !(b[i] == b'*' && b.get(i + 1) == Some(&b'/')) {
                blank(&mut out, b[i]);
                i += 1;
            }
            out.extend_from_slice(b"  ");
            i += 2;
        } else if c == b'r'
            && matches!(b.get(i + 1), Some(b'#') | Some(b'"'))
            && (!ident(b, i) || (b[i - 1] == b'b' && !ident(b, i - 1)))
        {
            // a raw string: r"…", r#"…"#
            let mut hashes = 0;
            let mut j = i + 1;
            while b.get(j) == Some(&b'#') {
                hashes += 1;
                j += 1;
            }
            if b.get(j) != Some(&b'"') {
                out.push(c);
                i += 1;
                continue;
            }
            let end = format!("\"{}", "#".repeat(hashes));
            let rest = &src[j + 1..];
            let len = rest.find(&end).map_or(rest.len(), |k| k + end.len());
            for &x in &b[i..j + 1 + len] {
                blank(&mut out, x);
            }
            i = j + 1 + len;
        } else if c == b'"' {
            blank(&mut out, c);
            i += 1;
            while i < b.len() && b[i] != b'"' {
                if b[i] == b'\\' {
                    blank(&mut out, b[i]);
                    i += 1;
                }
                if i < b.len() {
                    blank(&mut out, b[i]);
                    i += 1;
                }
            }
            blank(&mut out, b'"');
            i += 1;
        } else if c == b'\'' && (b.get(i + 2) == Some(&b'\'') || b.get(i + 1) == Some(&b'\\')) {
            // a char literal ('{', '\n', '\''), not a lifetime
            let mut j = i + 1;
            if b[j] == b'\\' {
                j += 2;
            } else {
                j += 1;
            }
            while j < b.len() && b[j] != b'\'' {
                j += 1;
            }
            out.extend(std::iter::repeat_n(b' ', j.min(b.len() - 1) + 1 - i));
            i = j + 1;
        } else {
            out.push(c);
            i += 1;
        }
    }
    String::from_utf8(out).expect("blanking keeps ASCII and whole characters")
}

fn ident(b: &[u8], i: usize) -> bool {
    i > 0 && (b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_')
}

/// The code with every item under `#[cfg(test)]` blanked; and the names of the modules
/// declared `#[cfg(test)] mod x;` (their files are test code).
fn without_tests(code: &str) -> (String, Vec<String>) {
    let mut out = code.as_bytes().to_vec();
    let mut test_files = Vec::new();
    let mut from = 0;
    while let Some(k) = code[from..].find("#[cfg(test)]") {
        let start = from + k;
        let b = code.as_bytes();
        // the item: up to its `;` (a `mod x;`, a `use`), its `,` (a field, an arm) or its
        // closing brace at depth 0, brackets of every kind counted (`[u8; 4]` holds no end);
        // a bracket that closes what it did not open (the last field's struct) ends it before
        let mut j = start + "#[cfg(test)]".len();
        let mut depth = 0i32;
        while j < b.len() {
            match b[j] {
                b'{' | b'(' | b'[' => depth += 1,
                b'}' | b')' | b']' => {
                    depth -= 1;
                    if depth < 0 {
                        break;
                    }
                    if depth == 0 && b[j] == b'}' {
                        j += 1;
                        break;
                    }
                }
                b';' | b',' if depth == 0 => break,
                _ => {}
            }
            j += 1;
        }
        // the `;` of a `mod x;` is part of the item
        j = (j + usize::from(matches!(b.get(j), Some(b';') | Some(b',')))).min(b.len());
        let item = &code[start..j];
        let words: Vec<&str> = item.split_whitespace().collect();
        if let Some(p) = words.iter().position(|w| *w == "mod")
            && let Some(name) = words.get(p + 1)
            && name.ends_with(';')
        {
            test_files.push(name.trim_end_matches(';').to_string());
        }
        for x in &mut out[start..j] {
            if *x != b'\n' {
                *x = b' ';
            }
        }
        from = j;
    }
    (String::from_utf8(out).unwrap(), test_files)
}

/// Every path a use-tree starting at `s` names, as segments (`a::{b, c::d}` gives a::b and
/// a::c::d); `self` inside braces names the prefix itself.
fn use_paths(s: &str) -> Vec<Vec<String>> {
    fn tree(s: &[u8], i: &mut usize, prefix: &[String], out: &mut Vec<Vec<String>>) {
        let mut path = prefix.to_vec();
        loop {
            while *i < s.len() && s[*i].is_ascii_whitespace() {
                *i += 1;
            }
            if *i < s.len() && s[*i] == b'{' {
                *i += 1;
                loop {
                    while *i < s.len() && (s[*i].is_ascii_whitespace() || s[*i] == b',') {
                        *i += 1;
                    }
                    if *i >= s.len() || s[*i] == b'}' {
                        *i += 1;
                        return;
                    }
                    tree(s, i, &path, out);
                }
            }
            let start = *i;
            while *i < s.len() && (s[*i].is_ascii_alphanumeric() || s[*i] == b'_' || s[*i] == b'*')
            {
                *i += 1;
            }
            let seg = std::str::from_utf8(&s[start..*i]).unwrap().to_string();
            if seg.is_empty() {
                out.push(path);
                return;
            }
            if seg != "self" {
                path.push(seg);
            }
            if s.get(*i) == Some(&b':') && s.get(*i + 1) == Some(&b':') {
                *i += 2;
                continue;
            }
            out.push(path);
            return;
        }
    }
    let mut out = Vec::new();
    let mut i = 0;
    tree(s.as_bytes(), &mut i, &[], &mut out);
    out
}

/// A file's module path: src/a/mod.rs is a, src/a/b.rs is a::b, src/lib.rs is the crate.
fn module_of(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).unwrap();
    let mut parts: Vec<String> = rel
        .iter()
        .map(|p| p.to_string_lossy().trim_end_matches(".rs").to_string())
        .collect();
    if parts.last().is_some_and(|l| l == "mod" || l == "lib") {
        parts.pop();
    }
    parts
}

/// The longest listed module a path lies in, as its index in the list.
fn place(list: &[Vec<String>], path: &[String]) -> Option<usize> {
    list.iter()
        .enumerate()
        .filter(|(_, m)| path.starts_with(m))
        .max_by_key(|(_, m)| m.len())
        .map(|(i, _)| i)
}

fn rs_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rs_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

struct Import {
    file: PathBuf,
    line: usize,
    from: usize,
    /// Where the path lies on the list; None: nowhere (`crate::*`, a name the root does not
    /// have as a listed module or an alias of one).
    to: Option<usize>,
    path: String,
}

/// The crate root's aliases of modules (`pub use scene::file as config;` in lib.rs).
fn root_aliases(src: &Path) -> Vec<(String, Vec<String>)> {
    let lib = code_only(&std::fs::read_to_string(src.join("lib.rs")).unwrap_or_default());
    lib.split(';')
        .filter_map(|st| {
            let st = st.trim();
            let rest = st.strip_prefix("pub use ")?;
            let (path, alias) = rest.split_once(" as ")?;
            let path: Vec<String> = path
                .trim()
                .trim_start_matches("crate::")
                .split("::")
                .map(String::from)
                .collect();
            Some((alias.trim().to_string(), path))
        })
        .collect()
}

/// Every import in the product code of `src`, placed on the list; files in no listed module.
fn imports(src: &Path, list: &[Vec<String>]) -> (Vec<Import>, Vec<PathBuf>) {
    let mut files = Vec::new();
    rs_files(src, &mut files);
    files.sort();
    // the files of test modules (declared `#[cfg(test)] mod x;`)
    let mut test_modules: BTreeSet<Vec<String>> = BTreeSet::new();
    let mut code = BTreeMap::new();
    for f in &files {
        let (c, tests) = without_tests(&code_only(&std::fs::read_to_string(f).unwrap()));
        let m = module_of(src, f);
        for t in tests {
            let mut p = m.clone();
            p.push(t);
            test_modules.insert(p);
        }
        code.insert(f.clone(), c);
    }
    let aliases = root_aliases(src);
    let mut found = Vec::new();
    let mut unplaced = Vec::new();
    for f in &files {
        let m = module_of(src, f);
        if test_modules.iter().any(|t| m.starts_with(t)) || m.is_empty() || m == ["main"] {
            continue;
        }
        let Some(from) = place(list, &m) else {
            unplaced.push(f.clone());
            continue;
        };
        let c = &code[f];
        let b = c.as_bytes();
        for (kw, base) in [
            ("crate::", Vec::new()),
            ("super::", m[..m.len().saturating_sub(1)].to_vec()),
            ("self::", m.clone()),
        ] {
            let mut at = 0;
            while let Some(k) = c[at..].find(kw) {
                let s = at + k;
                at = s + kw.len();
                if ident(b, s) || (s >= 2 && &c[s - 2..s] == "::") {
                    continue;
                }
                // `super::super::…`
                let mut base = base.clone();
                let mut rest = &c[at..];
                while let Some(r) = rest.strip_prefix("super::") {
                    base.pop();
                    rest = r;
                }
                let line = c[..s].matches('\n').count() + 1;
                for p in use_paths(rest) {
                    let mut full = base.clone();
                    full.extend(p);
                    if let Some((_, to)) = aliases.iter().find(|(a, _)| full.first() == Some(a)) {
                        full.splice(0..1, to.iter().cloned());
                    }
                    found.push(Import {
                        file: f.clone(),
                        line,
                        from,
                        to: place(list, &full),
                        path: full.join("::"),
                    });
                }
            }
        }
    }
    (found, unplaced)
}

#[test]
fn imports_point_down_the_layers() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let doc = std::fs::read_to_string(root.join("docs/ARCHITECTURE.md")).unwrap();
    let names = layers(&doc);
    assert!(
        names.len() > 10,
        "the list in docs/ARCHITECTURE.md: {names:?}"
    );
    let list: Vec<Vec<String>> = names
        .iter()
        .map(|n| n.split("::").map(String::from).collect())
        .collect();
    // no name in the list that is not a module (a module moved away leaves its line stale)
    for m in &list {
        let base = root.join("src").join(m.join("/"));
        assert!(
            base.with_extension("rs").is_file() || base.join("mod.rs").is_file(),
            "docs/ARCHITECTURE.md's Layers list `{}`, but src/ has no such module",
            m.join("::")
        );
    }
    let (found, unplaced) = imports(&root.join("src"), &list);
    assert!(
        unplaced.is_empty(),
        "files in no module of docs/ARCHITECTURE.md's Layers: {unplaced:?}"
    );
    assert!(found.len() > 100, "only {} imports read", found.len());
    let at = |i: &Import| {
        format!(
            "{}:{}",
            i.file.strip_prefix(root).unwrap().display(),
            i.line
        )
    };
    let nowhere: Vec<String> = found
        .iter()
        .filter(|i| i.to.is_none())
        .map(|i| format!("{}: `{}` lies in no listed module", at(i), i.path))
        .collect();
    assert!(
        nowhere.is_empty(),
        "paths the list cannot place:\n{}",
        nowhere.join("\n")
    );
    let up: Vec<String> = found
        .iter()
        .filter_map(|i| Some((i, i.to?)))
        .filter(|(i, to)| *to > i.from)
        .map(|(i, to)| {
            format!(
                "{}: `{}` uses `{}`, listed above it",
                at(i),
                names[i.from],
                names[to]
            )
        })
        .collect();
    assert!(
        up.is_empty(),
        "{} imports point up the layers:\n{}",
        up.len(),
        up.join("\n")
    );
}

#[test]
fn the_check_reads_use_trees_and_finds_an_upward_import() {
    // the reader itself: a nested tree, a path inside an expression, comments and strings
    let paths = use_paths("a::{b, c::{d, self}, e::*};");
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    assert_eq!(
        paths,
        vec![
            s(&["a", "b"]),
            s(&["a", "c", "d"]),
            s(&["a", "c"]),
            s(&["a", "e", "*"])
        ]
    );
    let code = code_only("let x = \"crate::render\"; // crate::service\nuse crate::scene::X;");
    assert!(!code.contains("render") && !code.contains("service"));
    assert!(code.contains("crate::scene::X"));
    let (t, files) = without_tests(
        "fn a() {}\n#[cfg(test)]\nmod tests { use crate::x; }\n#[cfg(test)]\nmod more;\nfn b() {}",
    );
    assert!(!t.contains("crate::x") && t.contains("fn b"));
    assert_eq!(files, vec!["more".to_string()]);
    // and a made-up crate whose bottom module uses its top one
    let dir = std::env::temp_dir().join(format!("endobridge-layers-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("low")).unwrap();
    std::fs::write(dir.join("lib.rs"), "pub mod low; pub mod high;").unwrap();
    // a field under cfg(test) ends at its struct's brace: the import after it is read; a
    // test function's `[u8; 4]` does not end it early: the test's import is not
    std::fs::write(
        dir.join("low/mod.rs"),
        "pub mod inner;\nuse crate::high::Up;\npub struct P { #[cfg(test)] calls: u32 }\n\
         use crate::high::Hidden;\n#[cfg(test)]\nfn t() -> [u8; 4] { crate::high::in_a_test() }\n",
    )
    .unwrap();
    std::fs::write(dir.join("low/inner.rs"), "use super::Fine;\n").unwrap();
    std::fs::write(
        dir.join("high.rs"),
        "use crate::low::{inner, Down};\nuse crate::*;\n",
    )
    .unwrap();
    let list = vec![vec!["low".to_string()], vec!["high".to_string()]];
    let (found, unplaced) = imports(&dir, &list);
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(unplaced.is_empty());
    let up: Vec<(usize, usize, usize)> = found
        .iter()
        .filter_map(|i| Some((i.from, i.to?, i.line)))
        .filter(|(from, to, _)| to > from)
        .collect();
    assert_eq!(up, vec![(0, 1, 2), (0, 1, 4)], "low/mod.rs lines 2 and 4");
    let nowhere: Vec<&str> = found
        .iter()
        .filter(|i| i.to.is_none())
        .map(|i| i.path.as_str())
        .collect();
    assert_eq!(
        nowhere,
        vec!["*"],
        "the glob of the crate root lies nowhere"
    );
    assert_eq!(found.len(), 6);
}
