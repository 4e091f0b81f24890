//! The repository stands alone (issue 13): nothing in its code, docs or manifests points to a
//! path outside it, every relative link of the Markdown files resolves (file and heading), the
//! licence files exist, and every package says what it is, under which licence, with a README.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The workspace root (this crate lives in `tests/`).
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default()
}

/// Every file of the repository with one of `exts`, outside build output and git's folder.
fn files(exts: &[&str]) -> Vec<PathBuf> {
    fn walk(dir: &Path, exts: &[&str], out: &mut Vec<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            let p = e.path();
            let name = e.file_name();
            let name = name.to_string_lossy();
            if p.is_dir() {
                if !matches!(name.as_ref(), "target" | ".git" | "corpus" | "artifacts") {
                    walk(&p, exts, out);
                }
            } else if exts.iter().any(|x| p.extension().is_some_and(|e| e == *x)) {
                out.push(p);
            }
        }
    }
    let mut out = Vec::new();
    walk(&root(), exts, &mut out);
    out.sort();
    out
}

#[test]
fn nothing_points_outside_the_repository() {
    let files = files(&["rs", "md", "toml", "py", "sh"]);
    assert!(files.len() > 50, "found only {} files", files.len());
    let mut bad = Vec::new();
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap_or_default();
        for (n, line) in text.lines().enumerate() {
            // The old out-of-repo contract was reached through a `shared` folder beside the
            // clone; the needles are split so this file does not match itself.
            if line.contains(concat!("shared", "/")) || line.contains(concat!("../../", "shared")) {
                bad.push(format!("{}:{}: {line}", f.display(), n + 1));
            }
        }
    }
    assert!(
        bad.is_empty(),
        "references outside the repo:\n{}",
        bad.join("\n")
    );
}

/// The GitHub anchor of a heading: lower case, punctuation other than `-` and `_` dropped,
/// spaces to `-`.
fn slug(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

/// The anchors of a Markdown file's headings (outside code blocks).
fn anchors(text: &str) -> BTreeSet<String> {
    let mut in_code = false;
    let mut out = BTreeSet::new();
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            in_code = !in_code;
        } else if !in_code && line.starts_with('#') {
            out.insert(slug(line.trim_start_matches('#')));
        }
    }
    out
}

/// The targets of the inline links `[text](target)` of a Markdown file, outside code.
fn link_targets(text: &str) -> Vec<String> {
    let mut in_code = false;
    let mut out = Vec::new();
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            in_code = !in_code;
            continue;
        }
        if in_code {
            continue;
        }
        let mut rest = line;
        while let Some(i) = rest.find("](") {
            let after = &rest[i + 2..];
            let Some(end) = after.find(')') else { break };
            out.push(after[..end].to_owned());
            rest = &after[end..];
        }
    }
    out
}

#[test]
fn every_relative_link_in_the_markdown_resolves() {
    let md = files(&["md"]);
    assert!(
        md.iter().any(|p| p.ends_with("docs/DESIGN.md"))
            && md.iter().any(|p| p.ends_with("docs/xbus.md"))
            && md.iter().any(|p| p.ends_with("docs/msharkf.md")),
        "the contract (docs/DESIGN.md, docs/xbus.md, docs/msharkf.md) is in the repo"
    );
    let mut checked = 0;
    let mut bad = Vec::new();
    for f in &md {
        let text = std::fs::read_to_string(f).unwrap_or_default();
        let dir = f.parent().unwrap_or(Path::new("."));
        for target in link_targets(&text) {
            if target.contains("://") || target.starts_with("mailto:") {
                continue;
            }
            let (path, anchor) = match target.split_once('#') {
                Some((p, a)) => (p, Some(a)),
                None => (target.as_str(), None),
            };
            let file = if path.is_empty() {
                f.clone()
            } else {
                dir.join(path)
            };
            checked += 1;
            if !file.exists() {
                bad.push(format!("{}: {target}: no such file", f.display()));
                continue;
            }
            if let Some(anchor) = anchor.filter(|a| !a.is_empty()) {
                let heads = anchors(&std::fs::read_to_string(&file).unwrap_or_default());
                if !heads.contains(anchor) {
                    bad.push(format!("{}: {target}: no such heading", f.display()));
                }
            }
        }
    }
    assert!(checked >= 10, "only {checked} relative links found");
    assert!(bad.is_empty(), "broken links:\n{}", bad.join("\n"));
}

#[test]
fn licences_exist_and_every_package_has_its_metadata() {
    let root = root();
    for f in ["LICENSE-MIT", "LICENSE-APACHE"] {
        let text = std::fs::read_to_string(root.join(f)).unwrap_or_default();
        assert!(text.len() > 1000, "{f} is missing or too short");
    }
    let out = Command::new(env!("CARGO"))
        .args([
            "metadata",
            "--no-deps",
            "--format-version",
            "1",
            "--offline",
        ])
        .current_dir(&root)
        .output()
        .expect("cargo metadata runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).expect("cargo metadata JSON");
    let packages = meta["packages"].as_array().cloned().unwrap_or_default();
    assert!(packages.len() >= 6, "{} packages", packages.len());
    for p in &packages {
        let name = p["name"].as_str().unwrap_or("?");
        for key in ["description", "license", "readme"] {
            let v = p[key].as_str().unwrap_or("");
            assert!(!v.is_empty(), "package {name} has no `{key}`");
        }
        assert_eq!(p["license"], "MIT OR Apache-2.0", "package {name}");
        let manifest = PathBuf::from(p["manifest_path"].as_str().unwrap_or(""));
        let readme = manifest
            .parent()
            .unwrap_or(Path::new("."))
            .join(p["readme"].as_str().unwrap_or(""));
        assert!(
            readme.is_file(),
            "package {name}: {} missing",
            readme.display()
        );
    }
    // The fuzz crate is outside the workspace: read its manifest directly.
    let fuzz = std::fs::read_to_string(root.join("fuzz/Cargo.toml")).unwrap_or_default();
    for key in ["description", "license", "readme"] {
        assert!(
            fuzz.lines().any(|l| l.starts_with(&format!("{key} = "))),
            "fuzz/Cargo.toml has no `{key}`"
        );
    }
    assert!(
        root.join("fuzz/README.md").is_file(),
        "fuzz/README.md missing"
    );
}
