//! Checks of the documentation as a product (self-contained, no shared
//! modules):
//! - no history words (a numbered work period, a bare issue number, "on a
//!   branch") in README.md, docs/, src/, scenarios/, tools/ and tests/:
//!   history belongs in CHANGELOG.md;
//! - every relative link and image in README.md and docs/ resolves;
//! - the generated references (docs/reference/scenario.md from
//!   `usm scenario reference`, docs/reference/cli.md from each command's
//!   `--help`) agree with the program.
//!
//! `USM_BLESS=1 cargo test --release --test suite docs_checks::` rewrites the
//! generated blocks from the program's current output.

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Files under `dir` (recursively) whose name ends with one of `exts` (all
/// files when `exts` is empty), skipping `node_modules` and hidden folders.
fn files_under(dir: &Path, exts: &[&str], out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let mut entries: Vec<_> = entries.filter_map(|e| e.ok()).map(|e| e.path()).collect();
    entries.sort();
    for path in entries {
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if path.is_dir() {
            if name != "node_modules" && !name.starts_with('.') {
                files_under(&path, exts, out);
            }
        } else if exts.is_empty() || exts.iter().any(|e| name.ends_with(e)) {
            out.push(path);
        }
    }
}

fn relative(path: &Path) -> String {
    path.strip_prefix(root())
        .unwrap_or(path)
        .display()
        .to_string()
}

fn is_word_byte(b: u8) -> bool {
    b.is_ascii_alphanumeric() || b == b'_'
}

/// The history words on one line, each as a short description.
fn history_hits(line: &str) -> Vec<String> {
    let lower = line.to_ascii_lowercase();
    let bytes = lower.as_bytes();
    let mut hits = Vec::new();
    // Branch status (a git branch, not a solution branch).
    for phrase in [
        "work period",
        "on its branch",
        "on the branch `",
        "not on main",
    ] {
        if lower.contains(phrase) {
            hits.push(format!("\"{phrase}\""));
        }
    }
    // "on a branch" as branch status; a solution branch ("on a branch
    // without folds", "of the resonance curve") is physics.
    for (pos, _) in lower.match_indices("on a branch") {
        let rest = lower[pos + "on a branch".len()..].trim_start();
        let physics = ["without", "with ", "of ", "that", "where", "whose"]
            .iter()
            .any(|w| rest.starts_with(w));
        if !physics {
            hits.push("\"on a branch\"".to_string());
        }
    }
    // A work-period word or "issue"/"item" followed by a number, with or
    // without a hash. (The test strings below are spliced with `concat!` so
    // that a plain grep of the tree finds none of them.)
    for word in [concat!("sess", "ion"), "issue", "item"] {
        let mut from = 0;
        while let Some(pos) = lower[from..].find(word) {
            let start = from + pos;
            let mut i = start + word.len();
            from = i;
            if start > 0 && is_word_byte(bytes[start - 1]) {
                continue;
            }
            if i < bytes.len() && bytes[i] == b's' {
                i += 1;
            }
            let spaces = i;
            while i < bytes.len() && bytes[i] == b' ' {
                i += 1;
            }
            if i == spaces {
                continue;
            }
            if i < bytes.len() && bytes[i] == b'#' {
                i += 1;
            }
            if i < bytes.len() && bytes[i].is_ascii_digit() {
                let mut end = i;
                while end < bytes.len() && bytes[end].is_ascii_digit() {
                    end += 1;
                }
                hits.push(format!("\"{}\"", &line[start..end]));
            }
        }
    }
    // Bare issue numbers: a hash and digits, not in a URL, not an HTML
    // entity, not a hex colour, not part of a word.
    for (start, _) in lower.match_indices('#') {
        let mut end = start + 1;
        while end < bytes.len() && bytes[end].is_ascii_digit() {
            end += 1;
        }
        if end == start + 1 {
            continue;
        }
        let before = if start > 0 { bytes[start - 1] } else { b' ' };
        if is_word_byte(before) || before == b'&' || before == b'/' {
            continue;
        }
        let after = if end < bytes.len() { bytes[end] } else { b' ' };
        if is_word_byte(after) {
            continue; // a hex colour or an identifier
        }
        if lower[..start].trim_end().ends_with("issue") {
            continue; // reported above as "issue #N"
        }
        let digits = end - start - 1;
        if digits == 3 || digits == 6 || digits == 8 {
            // hex colours of digits only (three, six or eight), unless
            // written as an issue reference (caught above)
            continue;
        }
        let token_start = lower[..start]
            .rfind(|c: char| c.is_whitespace() || c == '(' || c == '<' || c == '"')
            .map_or(0, |p| p + 1);
        if lower[token_start..start].contains("://") {
            continue;
        }
        hits.push(format!("bare issue number \"{}\"", &line[start..end]));
    }
    hits
}

/// Every file the history check reads.
fn history_files() -> Vec<PathBuf> {
    let root = root();
    let mut files = vec![root.join("README.md")];
    files_under(&root.join("docs"), &[".md"], &mut files);
    files_under(&root.join("src"), &[".rs"], &mut files);
    files_under(&root.join("scenarios"), &[".toml"], &mut files);
    files_under(&root.join("tools"), &[], &mut files);
    files_under(&root.join("tests"), &[".rs"], &mut files);
    files
}

#[test]
fn the_history_check_finds_what_it_must() {
    for line in [
        concat!("written in sess", "ion 14"),
        concat!("Sess", "ions 1-3 measured"),
        concat!("see #", "13"),
        concat!("(#", "8)"),
        "issue 12 says",
        concat!("issue #", "11's target"),
        "that is item 3's answer",
        "Item 2: the steady engine",
        "a work period",
        "the fix waits on its branch",
        "the fix waits on a branch",
        "kept on the branch `fix-x`",
        "the fix is not on main",
    ] {
        assert!(!history_hits(line).is_empty(), "missed: {line}");
    }
    for line in [
        "#[test]",
        "#![allow(x)]",
        concat!("fill=\"#", "1f77b4\""),
        concat!("color: #", "000000;"),
        "https://github.com/x/y/issues/13#issuecomment-1",
        concat!("https://example.org/a#", "12"),
        concat!("&#", "38;"),
        "[link](#anchor)",
        concat!("the sess", "ion's state"),
        "On a branch without folds the cycle has no history",
        "an issue with 3 parts",
        "on a branch without folds",
        "r#\"raw\"#",
    ] {
        assert!(
            history_hits(line).is_empty(),
            "false hit: {line}: {:?}",
            history_hits(line)
        );
    }
}

#[test]
fn no_history_words_in_the_repository() {
    let mut report = Vec::new();
    for path in history_files() {
        let Ok(text) = std::fs::read_to_string(&path) else {
            continue; // not text
        };
        if path.ends_with("tests/docs_checks.rs") {
            continue; // this file's own examples
        }
        for (n, line) in text.lines().enumerate() {
            for hit in history_hits(line) {
                report.push(format!("{}:{}: {hit}", relative(&path), n + 1));
            }
        }
    }
    assert!(
        report.is_empty(),
        "history words (move the history to CHANGELOG.md, state the finding in the present tense):\n{}",
        report.join("\n")
    );
}

/// The targets of Markdown links and images (`[..](target)`, `![..](target)`)
/// outside fenced code blocks and inline code, with their line numbers.
fn link_targets(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let mut fenced = false;
    for (n, line) in text.lines().enumerate() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced {
            continue;
        }
        // drop inline code spans
        let mut plain = String::new();
        let mut in_code = false;
        for c in line.chars() {
            if c == '`' {
                in_code = !in_code;
            } else if !in_code {
                plain.push(c);
            }
        }
        let mut rest = plain.as_str();
        while let Some(pos) = rest.find("](") {
            let after = &rest[pos + 2..];
            let Some(close) = after.find(')') else {
                break;
            };
            let target = after[..close].split_whitespace().next().unwrap_or("");
            let target = target.trim_start_matches('<').trim_end_matches('>');
            out.push((n + 1, target.to_string()));
            rest = &after[close..];
        }
    }
    out
}

/// GitHub's anchor of a heading: lower case, punctuation dropped (letters,
/// digits, `_`, `-` and spaces kept), spaces as hyphens.
fn heading_slug(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter(|c| c.is_alphanumeric() || *c == '_' || *c == '-' || *c == ' ')
        .map(|c| if c == ' ' { '-' } else { c })
        .collect()
}

/// Every heading anchor of a Markdown text (outside fenced code); repeated
/// slugs get `-1`, `-2`, ... as on GitHub.
fn heading_anchors(text: &str) -> std::collections::HashSet<String> {
    let mut seen = std::collections::HashMap::<String, usize>::new();
    let mut out = std::collections::HashSet::new();
    let mut fenced = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        let hashes = line.len() - line.trim_start_matches('#').len();
        if fenced || hashes == 0 || hashes > 6 || !line[hashes..].starts_with(' ') {
            continue;
        }
        let slug = heading_slug(line[hashes..].trim_end_matches('#'));
        let n = seen.entry(slug.clone()).or_insert(0);
        out.insert(if *n == 0 {
            slug.clone()
        } else {
            format!("{slug}-{n}")
        });
        *n += 1;
    }
    out
}

#[test]
fn every_relative_link_resolves() {
    let root = root();
    let mut files = vec![root.join("README.md")];
    files_under(&root.join("docs"), &[".md"], &mut files);
    let mut broken = Vec::new();
    let (mut checked, mut anchors_checked) = (0, 0);
    for path in &files {
        let text = std::fs::read_to_string(path).unwrap();
        for (line, target) in link_targets(&text) {
            if target.is_empty()
                || target.starts_with("http://")
                || target.starts_with("https://")
                || target.starts_with("mailto:")
            {
                continue;
            }
            let (file, anchor) = match target.split_once('#') {
                Some((file, anchor)) => (file, Some(anchor)),
                None => (target.as_str(), None),
            };
            let resolved = if file.is_empty() {
                path.clone()
            } else {
                path.parent().unwrap().join(file)
            };
            checked += 1;
            if !resolved.exists() {
                broken.push(format!("{}:{line}: {target}", relative(path)));
                continue;
            }
            if let (Some(anchor), true) = (anchor, file.is_empty() || file.ends_with(".md")) {
                anchors_checked += 1;
                let target_text = std::fs::read_to_string(&resolved).unwrap();
                if !heading_anchors(&target_text).contains(anchor) {
                    broken.push(format!(
                        "{}:{line}: {target} (no such heading)",
                        relative(path)
                    ));
                }
            }
        }
    }
    assert!(
        checked > 0 && anchors_checked > 0,
        "no relative links found"
    );
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
}

#[test]
fn heading_anchors_are_githubs() {
    let text = "# The model\n## Heading, with `code` and (parens)\n```\n# not a heading\n```\n\
                ## The model\n#no-space\n### Q = 272: what it sets";
    let anchors = heading_anchors(text);
    for a in [
        "the-model",
        "heading-with-code-and-parens",
        "the-model-1",
        "q--272-what-it-sets",
    ] {
        assert!(anchors.contains(a), "{a} missing from {anchors:?}");
    }
    assert_eq!(anchors.len(), 4);
}

#[test]
fn the_link_parser_reads_links_and_images() {
    let text = "see [a](docs/a.md#x) and ![fig](figures/f.svg \"title\")\n\
                ```\n[not](a/link.md)\n```\n`[code](x.md)` [b](<b c.md>)";
    let targets: Vec<String> = link_targets(text).into_iter().map(|(_, t)| t).collect();
    assert_eq!(targets, ["docs/a.md#x", "figures/f.svg", "b"]);
}

fn usm(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_usm"))
        .args(args)
        .output()
        .expect("usm runs");
    assert!(out.status.success(), "usm {args:?} failed");
    String::from_utf8(out.stdout).unwrap()
}

/// Checks (or with `USM_BLESS=1` rewrites) the text between
/// `<!-- BEGIN name -->` and `<!-- END name -->` in `file`.
fn generated_block(file: &str, name: &str, expected: &str) -> Result<(), String> {
    let path = root().join(file);
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{file}: {e}"))?;
    let begin = format!("<!-- BEGIN {name} -->\n");
    let end = format!("<!-- END {name} -->");
    let (Some(b), Some(e)) = (text.find(&begin), text.find(&end)) else {
        return Err(format!("{file}: no block {name}"));
    };
    let current = &text[b + begin.len()..e];
    if current == expected {
        return Ok(());
    }
    if std::env::var_os("USM_BLESS").is_some() {
        let new = format!("{}{expected}{}", &text[..b + begin.len()], &text[e..]);
        std::fs::write(&path, new).unwrap();
        return Ok(());
    }
    Err(format!(
        "{file}: block {name} differs from the program's output \
         (USM_BLESS=1 cargo test --release --test suite docs_checks:: rewrites it)"
    ))
}

#[test]
fn the_scenario_reference_is_the_programs() {
    let expected = usm(&["scenario", "reference"]);
    generated_block(
        "docs/reference/scenario.md",
        "usm scenario reference",
        &expected,
    )
    .unwrap();
}

/// docs/reference/mcap.md names every field of every topic's schema in the
/// topic's own section.
#[test]
fn the_mcap_reference_names_every_field() {
    let text = std::fs::read_to_string("docs/reference/mcap.md").unwrap();
    let mut missing = Vec::new();
    for (topic, fields) in usm::sim::topic_fields() {
        let heading = format!("## `{topic}`");
        let Some(start) = text.find(&heading) else {
            missing.push(format!("no section {heading}"));
            continue;
        };
        let body = &text[start + heading.len()..];
        let section = &body[..body.find("\n## ").unwrap_or(body.len())];
        for field in fields {
            if !section.contains(&format!("`{field}`")) {
                missing.push(format!("{topic}: `{field}`"));
            }
        }
    }
    assert!(
        missing.is_empty(),
        "docs/reference/mcap.md lacks {missing:?}"
    );
}

/// Every command whose `--help` docs/reference/cli.md carries.
const COMMANDS: &[&[&str]] = &[
    &[],
    &["run"],
    &["replay"],
    &["analyze"],
    &["plot"],
    &["inspect"],
    &["modes"],
    &["contact"],
    &["steady"],
    &["study"],
    &["bench"],
    &["scenario"],
    &["scenario", "check"],
    &["scenario", "show"],
    &["scenario", "reference"],
];

#[test]
fn the_cli_reference_is_the_programs() {
    let mut failures = Vec::new();
    for command in COMMANDS {
        let mut args: Vec<&str> = command.to_vec();
        args.push("--help");
        let help = usm(&args);
        let name = if command.is_empty() {
            "usm --help".to_string()
        } else {
            format!("usm {} --help", command.join(" "))
        };
        let expected = format!("```text\n{help}```\n");
        if let Err(e) = generated_block("docs/reference/cli.md", &name, &expected) {
            failures.push(e);
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
