//! Checkpoints of the authors' JAX/Equinox code (docs/spec.md §8): an `.eqx` file is a plain
//! concatenation of `.npy` records — the level; for each conv/quanv layer its weight, its bias
//! (`(C_out, 1, 1)` for Conv2d, `(C_out, 1)` for quanv) and, for quanv, five int64 scalars; then
//! the head: Linear weight `(10, 12544)` and bias `(10,)`, or DRU `ω (10, 16383)`, bias `(10,)`
//! and four int64 scalars `(L, in, out, qubits)`.
use crate::DataError;
use crate::npz::{NpyArray, NpyData, parse_npy};
use qcreep_params::state::{HostArray, StateDict, validate};
use std::path::Path;

/// Read an `.eqx` checkpoint into the state-dict layout; returns the level too.
pub fn read_eqx(path: &Path) -> Result<(u8, StateDict), DataError> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path.display(), e))?;
    parse_eqx(&bytes, path)
}

/// Parse the bytes of an `.eqx` checkpoint (`path` names it in errors).
pub fn parse_eqx(bytes: &[u8], path: &Path) -> Result<(u8, StateDict), DataError> {
    let mut records = Vec::new();
    let mut at = 0;
    while at < bytes.len() {
        let (a, used) = parse_npy(&bytes[at..], &format!("{}: record {} at byte {at}", path.display(), records.len()))?;
        records.push(a);
        at += used;
    }
    let mut it = records.into_iter().enumerate();
    let mut next = |what: &str| it.next().ok_or_else(|| DataError::format(path.display(), format!("ends before {what}")));
    let scalar = |(i, a): (usize, NpyArray), what: &str| -> Result<i64, DataError> {
        match (&a.data, a.shape.is_empty()) {
            (NpyData::Int(v), true) => Ok(v[0]),
            _ => Err(DataError::format(path.display(), format!("record {i} ({what}): expected an int64 scalar, found {} {:?}", a.kind(), a.shape))),
        }
    };
    let float = |(i, a): (usize, NpyArray), what: &str, shape: &[usize]| -> Result<HostArray, DataError> {
        let NpyData::Real(v) = a.data else {
            return Err(DataError::format(path.display(), format!("record {i} ({what}): expected a float array of shape {shape:?}, found {}", a.kind())));
        };
        if a.shape != shape {
            return Err(DataError::format(path.display(), format!("record {i} ({what}): expected shape {shape:?}, found {:?}", a.shape)));
        }
        Ok(HostArray::real(a.shape, v))
    };
    let level = scalar(next("the level")?, "level")?;
    if !(0..=2).contains(&level) {
        return Err(DataError::format(path.display(), format!("record 0 (level): expected 0, 1 or 2, found {level}")));
    }
    let level = level as u8;
    let mut sd = StateDict::new();
    // The first weight fixes the channel count.
    let mut c_in = None;
    for (l, co) in [(0usize, 32usize), (1, 16)] {
        let w = next("a layer weight")?;
        let ci = match c_in {
            None => w.1.shape.get(1).copied().filter(|&c| c == 1 || c == 3).ok_or_else(|| DataError::format(path.display(), format!("record {} (layers.0 weight): expected (32, C, …) with C = 1 or 3, found {:?}", w.0, w.1.shape)))?,
            Some(_) => 32,
        };
        c_in.get_or_insert(ci);
        if level == 0 {
            sd.insert(format!("layers.{l}.weight"), float(w, "conv weight", &[co, ci, 3, 3])?);
            let b = float(next("a conv bias")?, "conv bias", &[co, 1, 1])?;
            sd.insert(format!("layers.{l}.bias"), HostArray::real(vec![co], b.re));
        } else {
            sd.insert(format!("layers.{l}.weight"), float(w, "quanv weight", &[co, ci, 15])?);
            sd.insert(format!("layers.{l}.bias"), float(next("a quanv bias")?, "quanv bias", &[co, 1])?);
            for k in ["stride", "padding", "padding", "pad_h", "pad_w"] {
                let v = scalar(next(k)?, k)?;
                let want = if k == "stride" { 1 } else { 0 };
                if v != want {
                    return Err(DataError::format(path.display(), format!("quanv layer {l} {k}: expected {want} (the paper's model), found {v}")));
                }
            }
        }
    }
    if level == 2 {
        sd.insert("layers.3.params".into(), float(next("the DRU parameters")?, "DRU ω", &[10, 16383])?);
        sd.insert("layers.3.bias".into(), float(next("the DRU bias")?, "DRU bias", &[10])?);
        for (k, want) in [("L", 10), ("in", qcreep_params::FLAT_FEATURES as i64), ("out", 10), ("qubits", 7)] {
            let v = scalar(next(k)?, k)?;
            if v != want {
                return Err(DataError::format(path.display(), format!("DRU {k}: expected {want}, found {v}")));
            }
        }
    } else {
        sd.insert("layers.3.weight".into(), float(next("the linear weight")?, "linear weight", &[10, qcreep_params::FLAT_FEATURES])?);
        sd.insert("layers.3.bias".into(), float(next("the linear bias")?, "linear bias", &[10])?);
    }
    if let Some((i, _)) = it.next() {
        return Err(DataError::format(path.display(), format!("record {i}: unexpected trailing record after the head")));
    }
    validate(level, &sd).map_err(|e| DataError::format(path.display(), e.to_string()))?;
    Ok((level, sd))
}
