//! Helpers shared by the CLI's test binaries.
#![allow(dead_code)] // each test binary uses its own part of these
use qcreep_conformance::bridge::{self, Rng};
use qcreep_data::npz::{NpyArray, NpyData, write_npz};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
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

/// Seeded random parameters of `level` with `c` input channels, in the P.npz layout.
pub fn write_params(path: &Path, level: u8, c: usize, complex: bool, seed: u64) {
    let mut r = Rng(seed);
    let p = qcreep_reference::model::random_params(level, c, complex, &mut || r.uniform());
    let sd = bridge::to_state(&p);
    let arrays: BTreeMap<String, NpyArray> = sd
        .into_iter()
        .map(|(k, a)| (k, NpyArray::from(a)))
        .collect();
    write_npz(path, &arrays).unwrap();
}

/// `b` seeded images in [-1, 1) (and the labels, when given), in the X.npz layout.
pub fn write_inputs(path: &Path, b: usize, c: usize, labels: Option<Vec<i64>>) {
    let mut r = Rng(7);
    let mut arrays = BTreeMap::new();
    arrays.insert("images".to_string(), NpyArray { shape: vec![b, c, 32, 32], data: NpyData::Real((0..b * c * 1024).map(|_| 2.0 * r.uniform() - 1.0).collect()) });
    if let Some(l) = labels {
        arrays.insert("labels".to_string(), NpyArray { shape: vec![l.len()], data: NpyData::Int(l) });
    }
    write_npz(path, &arrays).unwrap();
}

/// An array's values as f64 (the real part of complex ones).
pub fn real(a: &NpyArray) -> Vec<f64> {
    match &a.data {
        NpyData::Real(v) => v.clone(),
        NpyData::Complex(re, _) => re.clone(),
        NpyData::Int(v) => v.iter().map(|&x| x as f64).collect(),
    }
}
