//! `docs/cli.md` is the command-line reference as built: below its prose, one section per
//! command holding that command's `--help`, for every command and subcommand the binary lists.
//! This test regenerates those sections from the binary and fails when the page differs, so the
//! reference cannot drift from the code. After a change of flags or help text, rewrite the page
//! with `GYROFREE_BLESS=1 cargo test -p gyrofree --test cli_doc`.

mod common;

use std::path::PathBuf;

/// The page's first generated heading; everything above it is hand-written prose.
const FIRST: &str = "## gyrofree\n";

fn help(path: &[&str]) -> String {
    let out = common::bin()
        .args(path)
        .arg("--help")
        // clap wraps to the terminal only with its `wrap_help` feature (not enabled); the
        // variable is pinned anyway so that the text cannot depend on who runs the test.
        .env("COLUMNS", "100")
        .output()
        .expect("the gyrofree binary runs");
    assert!(out.status.success(), "{path:?} --help failed");
    String::from_utf8(out.stdout).expect("help is UTF-8")
}

/// The subcommands a help text lists under `Commands:` (without `help`).
fn subcommands(text: &str) -> Vec<String> {
    let mut names = Vec::new();
    let mut inside = false;
    for line in text.lines() {
        if line == "Commands:" {
            inside = true;
        } else if inside {
            let Some(rest) = line.strip_prefix("  ") else {
                break;
            };
            if let Some(name) = rest.split_whitespace().next()
                && name != "help"
                && !rest.starts_with(' ')
            {
                names.push(name.to_string());
            }
        }
    }
    names
}

/// Every command path in the order `--help` lists them, depth first.
fn sections(path: &mut Vec<String>, out: &mut String) {
    let args: Vec<&str> = path.iter().map(String::as_str).collect();
    let text = help(&args);
    let heading = if path.is_empty() {
        "gyrofree".to_string()
    } else {
        format!("gyrofree {}", path.join(" "))
    };
    out.push_str(&format!(
        "## {heading}\n\n```\n{}\n```\n\n",
        text.trim_end()
    ));
    for sub in subcommands(&text) {
        path.push(sub);
        sections(path, out);
        path.pop();
    }
}

#[test]
fn cli_reference_is_current() {
    let page = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../docs/cli.md");
    let text = std::fs::read_to_string(&page).expect("docs/cli.md exists");
    let start = text
        .find(FIRST)
        .expect("docs/cli.md has its generated part, from '## gyrofree'");
    let mut generated = String::new();
    sections(&mut Vec::new(), &mut generated);
    let expected = format!("{}{}", &text[..start], generated.trim_end());
    let expected = format!("{expected}\n");
    if std::env::var_os("GYROFREE_BLESS").is_some() {
        std::fs::write(&page, &expected).expect("docs/cli.md is writable");
        return;
    }
    if text != expected {
        let line = text
            .lines()
            .zip(expected.lines())
            .position(|(a, b)| a != b)
            .map_or_else(|| "the length".to_string(), |i| format!("line {}", i + 1));
        panic!(
            "docs/cli.md differs from the binary's --help (first at {line}); rewrite it with \
             GYROFREE_BLESS=1 cargo test -p gyrofree --test cli_doc"
        );
    }
}

#[test]
fn subcommands_are_read_from_the_help() {
    let text = "About\n\nCommands:\n  simulate  Simulate\n  layout    Layouts\n             more\n  help      Print\n\nOptions:\n  -h\n";
    assert_eq!(subcommands(text), ["simulate", "layout"]);
}
