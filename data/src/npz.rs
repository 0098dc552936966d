//! `.npy` and `.npz` (NumPy) reading and writing, self-contained and defensive: every header
//! field is checked against the file before anything is allocated from it, and writes are
//! atomic (temporary file + rename).
//!
//! Supported element types: `f4`, `f8`, `c8`, `c16`, `i4`, `i8`, `u1`, `b1`, little-endian
//! (or byte-order-free); C or Fortran order.
use crate::DataError;
use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::path::Path;

/// Largest array accepted, in elements (2³¹: 16 GiB of complex128 is more than any model here).
pub const MAX_ELEMENTS: usize = 1 << 31;

/// An array read from a `.npy` record.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    /// Shape.
    pub shape: Vec<usize>,
    /// Values, C order.
    pub data: NpyData,
}

/// The values of an array, by element kind.
#[derive(Debug, Clone, PartialEq)]
pub enum NpyData {
    /// Real floats (from `f4` or `f8`).
    Real(Vec<f64>),
    /// Complex floats (from `c8` or `c16`): real parts, imaginary parts.
    Complex(Vec<f64>, Vec<f64>),
    /// Integers (from `i4`, `i8`, `u1`, `b1`).
    Int(Vec<i64>),
}

impl From<qcreep_params::state::HostArray> for NpyArray {
    /// A state-dict array as a `.npy` array: complex when it has an imaginary part.
    fn from(a: qcreep_params::state::HostArray) -> Self {
        let data = match a.im {
            Some(im) => NpyData::Complex(a.re, im),
            None => NpyData::Real(a.re),
        };
        NpyArray { shape: a.shape, data }
    }
}

impl NpyArray {
    /// As a state-dict array (complex when complex); `None` for integers.
    pub fn into_host(self) -> Option<qcreep_params::state::HostArray> {
        let (re, im) = match self.data {
            NpyData::Real(v) => (v, None),
            NpyData::Complex(re, im) => (re, Some(im)),
            NpyData::Int(_) => return None,
        };
        Some(qcreep_params::state::HostArray { shape: self.shape, re, im })
    }
    /// Number of elements.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }
    /// Whether empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The element kind, for messages.
    pub fn kind(&self) -> &'static str {
        match self.data {
            NpyData::Real(_) => "real",
            NpyData::Complex(..) => "complex",
            NpyData::Int(_) => "integer",
        }
    }
}

/// Parse one `.npy` record from the front of `bytes`; returns the array and the bytes used.
pub fn parse_npy(bytes: &[u8], path: &str) -> Result<(NpyArray, usize), DataError> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(DataError::format(path, "not a .npy record: magic \\x93NUMPY missing"));
    }
    let major = bytes[6];
    let (hlen, start): (usize, usize) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 => {
            if bytes.len() < 12 {
                return Err(DataError::format(path, "truncated .npy header"));
            }
            (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12)
        }
        v => return Err(DataError::format(path, format!("unsupported .npy version {v}.x (expected 1, 2 or 3)"))),
    };
    let end = start.checked_add(hlen).filter(|&e| e <= bytes.len()).ok_or_else(|| {
        DataError::format(path, format!("header length {hlen} runs past the end of the data ({} bytes)", bytes.len()))
    })?;
    let header = std::str::from_utf8(&bytes[start..end]).map_err(|_| DataError::format(path, "header is not text"))?;
    let descr = dict_str(header, "descr").ok_or_else(|| DataError::format(path, "header has no 'descr'"))?;
    let fortran = match dict_raw(header, "fortran_order").map(str::trim) {
        Some(s) if s.starts_with("True") => true,
        Some(s) if s.starts_with("False") => false,
        _ => return Err(DataError::format(path, "header has no 'fortran_order' True/False")),
    };
    let shape = parse_shape(header).ok_or_else(|| DataError::format(path, "header has no valid 'shape' tuple"))?;
    let n = shape
        .iter()
        .try_fold(1usize, |a, &d| a.checked_mul(d))
        .filter(|&n| n <= MAX_ELEMENTS)
        .ok_or_else(|| DataError::format(path, format!("shape {shape:?} has more than {MAX_ELEMENTS} elements")))?;
    // The descr starts with an ASCII byte-order character; anything else (a multi-byte first
    // character made `split_at(1)` panic, found by fuzzing) is an unsupported dtype.
    let (order, kind) = match descr.as_bytes().first() {
        Some(b'<' | b'>' | b'|' | b'=') => descr.split_at(1),
        _ => ("?", ""),
    };
    if order == ">" && kind != "u1" && kind != "b1" {
        return Err(DataError::format(path, format!("big-endian dtype {descr:?} is not supported (expected '<' or '|')")));
    }
    let size = match kind {
        "f4" | "i4" => 4,
        "f8" | "i8" | "c8" => 8,
        "c16" => 16,
        "u1" | "b1" => 1,
        _ => return Err(DataError::format(path, format!("dtype {descr:?} is not supported (expected f4, f8, c8, c16, i4, i8, u1, b1)"))),
    };
    let need = n * size;
    let body = &bytes[end..];
    if body.len() < need {
        return Err(DataError::format(path, format!("data truncated: shape {shape:?} of {descr} needs {need} bytes, found {}", body.len())));
    }
    let body = &body[..need];
    let chunk = |i: usize, w: usize| &body[i * w..(i + 1) * w];
    let f64s = |w: usize, m: usize| -> Vec<f64> {
        (0..m)
            .map(|i| match w {
                4 => f32::from_le_bytes(chunk(i, 4).try_into().expect("4 bytes")) as f64,
                _ => f64::from_le_bytes(chunk(i, 8).try_into().expect("8 bytes")),
            })
            .collect()
    };
    let mut data = match kind {
        "f4" => NpyData::Real(f64s(4, n)),
        "f8" => NpyData::Real(f64s(8, n)),
        "c8" | "c16" => {
            let all = f64s(size / 2, 2 * n);
            NpyData::Complex(all.iter().step_by(2).copied().collect(), all.iter().skip(1).step_by(2).copied().collect())
        }
        "i4" => NpyData::Int((0..n).map(|i| i32::from_le_bytes(chunk(i, 4).try_into().expect("4")) as i64).collect()),
        "i8" => NpyData::Int((0..n).map(|i| i64::from_le_bytes(chunk(i, 8).try_into().expect("8"))).collect()),
        _ => NpyData::Int(body.iter().map(|&b| b as i64).collect()),
    };
    if fortran && shape.len() > 1 {
        data = match data {
            NpyData::Real(v) => NpyData::Real(f_to_c(&v, &shape)),
            NpyData::Complex(a, b) => NpyData::Complex(f_to_c(&a, &shape), f_to_c(&b, &shape)),
            NpyData::Int(v) => NpyData::Int(f_to_c(&v, &shape)),
        };
    }
    Ok((NpyArray { shape, data }, end + need))
}

fn f_to_c<T: Copy>(v: &[T], shape: &[usize]) -> Vec<T> {
    let n = v.len();
    let mut out = Vec::with_capacity(n);
    let nd = shape.len();
    let mut idx = vec![0usize; nd];
    for _ in 0..n {
        // Fortran flat index of the C-order multi-index.
        let mut f = 0;
        let mut stride = 1;
        for k in 0..nd {
            f += idx[k] * stride;
            stride *= shape[k];
        }
        out.push(v[f]);
        for k in (0..nd).rev() {
            idx[k] += 1;
            if idx[k] < shape[k] {
                break;
            }
            idx[k] = 0;
        }
    }
    out
}

fn dict_raw<'a>(h: &'a str, key: &str) -> Option<&'a str> {
    let pat = format!("'{key}'");
    let i = h.find(&pat)? + pat.len();
    let rest = h[i..].trim_start();
    rest.strip_prefix(':')
}

fn dict_str(h: &str, key: &str) -> Option<String> {
    let r = dict_raw(h, key)?.trim_start();
    let q = r.chars().next()?;
    if q != '\'' && q != '"' {
        return None;
    }
    let body = &r[1..];
    Some(body[..body.find(q)?].to_string())
}

fn parse_shape(h: &str) -> Option<Vec<usize>> {
    let r = dict_raw(h, "shape")?.trim_start().strip_prefix('(')?;
    let inner = &r[..r.find(')')?];
    inner.split(',').map(str::trim).filter(|s| !s.is_empty()).map(|s| s.trim_end_matches('L').parse::<usize>().ok()).collect()
}

/// Read every array of a `.npz` file, keyed by name without the `.npy` suffix.
pub fn read_npz(path: &Path) -> Result<BTreeMap<String, NpyArray>, DataError> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path.display(), e))?;
    parse_npz(&bytes, &path.display().to_string())
}

/// Parse the bytes of a `.npz` archive (`p` names it in errors).
pub fn parse_npz(bytes: &[u8], p: &str) -> Result<BTreeMap<String, NpyArray>, DataError> {
    let file_len = bytes.len() as u64;
    let mut zip = zip::ZipArchive::new(std::io::Cursor::new(bytes)).map_err(|e| DataError::format(p, format!("not a valid .npz (zip) archive: {e}")))?;
    let mut out = BTreeMap::new();
    for i in 0..zip.len() {
        let mut entry = zip.by_index(i).map_err(|e| DataError::format(p, format!("zip entry {i}: {e}")))?;
        let name = entry.name().map_err(|e| DataError::format(&p, format!("zip entry {i} has a bad name: {e}")))?.to_string();
        let key = name.strip_suffix(".npy").unwrap_or(&name).to_string();
        let declared = entry.size();
        // Deflate can expand; cap the read so a lying header cannot make us allocate gigabytes.
        let cap = (MAX_ELEMENTS as u64 * 16 + 4096).min(declared.max(file_len.saturating_mul(1100)) + 4096);
        let mut buf = Vec::new();
        (&mut entry).take(cap).read_to_end(&mut buf).map_err(|e| DataError::format(&p, format!("entry {name}: {e}")))?;
        let (arr, used) = parse_npy(&buf, &format!("{p}:{name}"))?;
        if used != buf.len() {
            return Err(DataError::format(&p, format!("entry {name}: {} bytes of trailing data after the array", buf.len() - used)));
        }
        if out.insert(key.clone(), arr).is_some() {
            return Err(DataError::format(p, format!("entry {name}: key {key} appears twice")));
        }
    }
    Ok(out)
}

/// Float width of written arrays.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Width {
    /// `<f8` / `<c16` (exact for every value qcreep holds).
    F64,
    /// `<f4` / `<c8` (PyTorch's default `float32` / `complex64`; values are rounded).
    F32,
}

/// Encode one array as a `.npy` v1.0 record (`<f8`, `<c16` or `<i8`).
pub fn encode_npy(a: &NpyArray) -> Vec<u8> {
    encode_npy_as(a, Width::F64)
}

/// Encode one array as a `.npy` v1.0 record with floats of the given width (`<i8` for integers).
pub fn encode_npy_as(a: &NpyArray, width: Width) -> Vec<u8> {
    let single = width == Width::F32;
    let descr = match a.data {
        NpyData::Real(_) if single => "<f4",
        NpyData::Complex(..) if single => "<c8",
        NpyData::Real(_) => "<f8",
        NpyData::Complex(..) => "<c16",
        NpyData::Int(_) => "<i8",
    };
    let shape = match a.shape.len() {
        0 => "()".to_string(),
        1 => format!("({},)", a.shape[0]),
        _ => format!("({})", a.shape.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", ")),
    };
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    let total = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - total % 64) % 64));
    header.push('\n');
    let mut out = Vec::with_capacity(header.len() + 10 + a.len() * 16);
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    let put = |out: &mut Vec<u8>, x: f64| {
        if single {
            out.extend_from_slice(&(x as f32).to_le_bytes())
        } else {
            out.extend_from_slice(&x.to_le_bytes())
        }
    };
    match &a.data {
        NpyData::Real(v) => v.iter().for_each(|&x| put(&mut out, x)),
        NpyData::Complex(re, im) => re.iter().zip(im).for_each(|(&x, &y)| {
            put(&mut out, x);
            put(&mut out, y);
        }),
        NpyData::Int(v) => v.iter().for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
    }
    out
}

/// Write arrays to a `.npz` (stored, uncompressed) atomically: built in memory, then written to
/// a temporary file in the same folder and renamed over `path` ([`qcreep_reports::write_atomic`]).
pub fn write_npz(path: &Path, arrays: &BTreeMap<String, NpyArray>) -> Result<(), DataError> {
    write_npz_as(path, arrays, Width::F64)
}

/// [`write_npz`] with floats of the given width.
pub fn write_npz_as(path: &Path, arrays: &BTreeMap<String, NpyArray>, width: Width) -> Result<(), DataError> {
    let p = path.display().to_string();
    Ok(qcreep_reports::write_atomic(path, &encode_npz(arrays, width, &p)?)?)
}

/// The bytes of a `.npz` archive (stored, uncompressed) holding `arrays` (`p` names it in errors).
pub fn encode_npz(arrays: &BTreeMap<String, NpyArray>, width: Width, p: &str) -> Result<Vec<u8>, DataError> {
    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let opts = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored).large_file(true);
    for (k, a) in arrays {
        zip.start_file(format!("{k}.npy"), opts).map_err(|e| DataError::format(p, e.to_string()))?;
        zip.write_all(&encode_npy_as(a, width)).map_err(|e| DataError::io(p, e))?;
    }
    Ok(zip.finish().map_err(|e| DataError::format(p, e.to_string()))?.into_inner())
}
