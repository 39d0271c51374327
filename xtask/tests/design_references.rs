//! Every section reference `§N` or `§N.M` in the workspace's Rust sources and docs names a
//! heading of the design document, `docs/design.md` (`## §N …`, `### §N.M …`); a range
//! `§N–M` names both ends. The references are how the code cites its mathematics, so one that
//! resolves to nothing is a broken citation.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The section numbers of the design document's headings.
fn headings(design: &str) -> BTreeSet<String> {
    design
        .lines()
        .filter(|l| l.starts_with('#'))
        .filter_map(|l| l.trim_start_matches('#').trim().strip_prefix('§'))
        .filter_map(|rest| rest.split_whitespace().next())
        .map(str::to_owned)
        .collect()
}

/// The section numbers a text cites: `§2`, `§8.3`, both ends of `§4–5`; a trailing full stop
/// ends a sentence, not a number.
fn references(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for (i, _) in text.match_indices('§') {
        let rest = &text[i + '§'.len_utf8()..];
        let number: String = rest
            .chars()
            .take_while(|c| c.is_ascii_digit() || *c == '.')
            .collect();
        let number = number.trim_end_matches('.').to_owned();
        if number.is_empty() {
            continue;
        }
        let after = &rest[number.len()..];
        if let Some(end) = after.strip_prefix('–').or_else(|| after.strip_prefix('-')) {
            let end: String = end.chars().take_while(char::is_ascii_digit).collect();
            if !end.is_empty() {
                out.push(end);
            }
        }
        out.push(number);
    }
    out
}

/// The `.rs` and `.md` files under `dir`, `target` and hidden folders left out.
fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') || name == "target" {
            continue;
        }
        if path.is_dir() {
            sources(&path, out);
        } else if name.ends_with(".rs") || name.ends_with(".md") {
            out.push(path);
        }
    }
}

#[test]
fn the_reference_parser_reads_numbers_ranges_and_sentence_ends() {
    assert_eq!(references("design §8."), ["8"]);
    assert_eq!(references("(design §8.3's box)"), ["8.3"]);
    assert_eq!(references("design §4–5: both"), ["5", "4"]);
    assert_eq!(references("§3/§6"), ["3", "6"]);
    assert!(references("a lone § sign").is_empty());
    let h = headings("# Title\n## §1 What\n### §8.3 Kinova\n## Dependencies\n");
    assert_eq!(h.into_iter().collect::<Vec<_>>(), ["1", "8.3"]);
}

#[test]
fn every_section_reference_names_a_heading_of_the_design_document() {
    let root = workspace_root();
    let design = std::fs::read_to_string(root.join("docs/design.md")).expect("docs/design.md");
    let sections = headings(&design);
    assert!(
        sections.contains("1") && sections.contains("9"),
        "{sections:?}"
    );
    let mut files = Vec::new();
    for dir in ["crates", "xtask", "docs"] {
        sources(&root.join(dir), &mut files);
    }
    files.push(root.join("README.md"));
    assert!(files.len() > 100, "found only {} files", files.len());
    let mut broken = Vec::new();
    for file in &files {
        let text = std::fs::read_to_string(file).unwrap_or_default();
        if text.contains(concat!("SP", "EC §")) {
            broken.push(format!(
                "{}: cites the old specification, not design §",
                file.display()
            ));
        }
        for number in references(&text) {
            if !sections.contains(&number) {
                broken.push(format!("{}: §{number}", file.display()));
            }
        }
    }
    assert!(
        broken.is_empty(),
        "unresolved section references:\n{}",
        broken.join("\n")
    );
}
