//! The repository stands on its own, and its CLI reference says what the binary does.
//!
//! - No tracked file but `.ci/run` names the folder that CI copies beside the clone (the one
//!   that held the spec, the fixtures and the peers before they moved into the repository):
//!   `.ci/run` alone may hand its paper source to the tests.
//! - `docs/cli.md` carries every subcommand's `--help` between two markers, so every flag, default
//!   and possible value is in the reference; a flag added without its documentation fails here.
//!   `QCREEP_BLESS_DOCS=1 cargo test --workspace --test standalone` rewrites the block.
//! - The CI examples (`docs/ci/*.yml`) call only subcommands and flags the binary has.
use std::path::{Path, PathBuf};
use std::process::Command;

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Tracked and untracked-but-not-ignored files, as the clone CI tests would hold them.
fn repository_files() -> Vec<String> {
    let o = Command::new("git").arg("-C").arg(workspace()).args(["ls-files", "--cached", "--others", "--exclude-standard", "-z"]).output().expect("git runs");
    assert!(o.status.success(), "git ls-files: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap().split('\0').filter(|f| !f.is_empty()).map(str::to_string).collect()
}

#[test]
fn no_file_but_the_ci_entry_point_names_the_folder_beside_the_clone() {
    // Spelt in two pieces, so that this file does not name it.
    let needle = format!("{}{}", "../", "shared");
    let mut offenders = Vec::new();
    let files = repository_files();
    assert!(files.iter().any(|f| f == "Cargo.toml"), "git ls-files listed no Cargo.toml: {files:?}");
    for f in files.iter().filter(|f| f.as_str() != ".ci/run") {
        let Ok(bytes) = std::fs::read(workspace().join(f)) else { continue };
        let text = String::from_utf8_lossy(&bytes);
        for (n, line) in text.lines().enumerate().filter(|(_, l)| l.contains(&needle)) {
            offenders.push(format!("{f}:{}: {}", n + 1, line.trim()));
        }
    }
    assert!(offenders.is_empty(), "{} lines name {needle}:\n{}", offenders.len(), offenders.join("\n"));
}

const BEGIN: &str = "<!-- BEGIN generated: every subcommand's --help (cli/tests/standalone.rs) -->";
const END: &str = "<!-- END generated -->";

/// The subcommands listed under `Commands:` in a help text (`help` itself left out).
fn subcommands(help: &str) -> Vec<String> {
    help.split("Commands:")
        .nth(1)
        .map(|s| s.split("\n\n").next().unwrap_or(""))
        .unwrap_or("")
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .map(str::to_string)
        .collect()
}

fn help_of(path: &[String]) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_qcreep")).args(path).arg("--help").output().unwrap();
    assert!(o.status.success(), "qcreep {} --help: {}", path.join(" "), String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

/// Every command's help, depth first, as markdown sections.
fn reference(path: &mut Vec<String>, out: &mut String) {
    let help = help_of(path);
    let title = if path.is_empty() { "qcreep".to_string() } else { format!("qcreep {}", path.join(" ")) };
    out.push_str(&format!("\n### `{title}`\n\n```text\n{}\n```\n", help.trim_end()));
    for sub in subcommands(&help) {
        path.push(sub);
        reference(path, out);
        path.pop();
    }
}

#[test]
fn the_cli_reference_holds_every_subcommands_help() {
    let mut generated = String::new();
    reference(&mut Vec::new(), &mut generated);
    assert!(generated.contains("### `qcreep bench gate`") && generated.contains("### `qcreep study collect`"), "the walk missed nested subcommands");
    let path = workspace().join("docs/cli.md");
    let doc = std::fs::read_to_string(&path).expect("docs/cli.md");
    let (Some(b), Some(e)) = (doc.find(BEGIN), doc.find(END)) else { panic!("docs/cli.md lacks the markers {BEGIN} … {END}") };
    let current = &doc[b + BEGIN.len()..e];
    let wanted = format!("{generated}\n");
    if std::env::var_os("QCREEP_BLESS_DOCS").is_some() {
        let new = format!("{}{BEGIN}{wanted}{}", &doc[..b], &doc[e..]);
        std::fs::write(&path, new).unwrap();
        return;
    }
    if current != wanted {
        let first = current.lines().zip(wanted.lines()).enumerate().find(|(_, (a, b))| a != b);
        panic!(
            "docs/cli.md's generated reference differs from the binary's --help (first difference: {first:?}); run QCREEP_BLESS_DOCS=1 cargo test --workspace --test standalone and review the diff"
        );
    }
}

/// The `qcreep …` command lines of a CI file: the words after `qcreep` (up to a quote or the
/// end of the line), for lines that run the binary.
fn invocations(text: &str) -> Vec<Vec<String>> {
    text.lines()
        .filter(|l| !l.trim_start().starts_with('#'))
        .filter_map(|l| l.split_once("qcreep ").filter(|(before, _)| before.ends_with("debug/") || before.ends_with("-- ")).map(|(_, rest)| rest))
        .map(|rest| rest.split('"').next().unwrap_or("").split_whitespace().map(str::to_string).collect())
        .collect()
}

#[test]
fn the_ci_examples_use_only_commands_and_flags_the_binary_has() {
    let mut checked = 0;
    let mut wrong = Vec::new();
    for f in ["docs/ci/github-actions.yml", "docs/ci/gitlab-ci.yml"] {
        let text = std::fs::read_to_string(workspace().join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        for words in invocations(&text) {
            let path: Vec<String> = words.iter().take_while(|w| !w.starts_with('-')).cloned().collect();
            let help = Command::new(env!("CARGO_BIN_EXE_qcreep")).args(&path).arg("--help").output().unwrap();
            if !help.status.success() || path.is_empty() {
                wrong.push(format!("{f}: qcreep {} is not a subcommand", path.join(" ")));
                continue;
            }
            let help = String::from_utf8_lossy(&help.stdout).to_string();
            for flag in words.iter().filter(|w| w.starts_with("--")) {
                if !help.contains(&format!("{flag} ")) && !help.contains(&format!("{flag}\n")) {
                    wrong.push(format!("{f}: qcreep {} has no {flag}", path.join(" ")));
                }
            }
            checked += 1;
        }
    }
    assert!(checked >= 6, "found only {checked} qcreep command lines in docs/ci/");
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}
