//! Helpers shared by the CLI's test binaries.
use std::path::PathBuf;
use std::process::Command;

/// The `qcreep` binary under test.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_qcreep"))
}

/// A fresh, empty folder `qcreep-{name}-{pid}` under the system's temp folder.
pub fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("qcreep-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
