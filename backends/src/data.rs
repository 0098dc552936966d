//! Datasets: MNIST / Fashion-MNIST IDX files (gzipped or not), preprocessed exactly as SPEC §7:
//! 28×28 images padded to 32×32 with raw pixel value 0 **before** normalisation, then `x/255`,
//! then `(x − 0.5)/0.5`, so the border is −1.
//!
//! Every header field is checked against the file before anything is allocated from it.
use crate::BackendError;
use std::io::Read;
use std::path::{Path, PathBuf};

/// Images `(N, C, 32, 32)` normalised, and labels.
#[derive(Debug, Clone)]
pub struct Dataset {
    /// Number of images.
    pub n: usize,
    /// Channels.
    pub c: usize,
    /// Images, C order `(N, C, 32, 32)`.
    pub images: Vec<f32>,
    /// Labels in `0..10`.
    pub labels: Vec<u8>,
}

/// Largest IDX file accepted after decompression (70,000 28×28 images are 55 MB).
pub const MAX_IDX_BYTES: u64 = 1 << 30;

fn fmt(path: &Path, what: impl Into<String>) -> BackendError {
    BackendError::Format { path: path.display().to_string(), what: what.into() }
}

/// Read a whole IDX file, gunzipping when it starts with the gzip magic.
pub fn read_maybe_gz(path: &Path) -> Result<Vec<u8>, BackendError> {
    let raw = std::fs::read(path).map_err(|e| BackendError::Io { path: path.display().to_string(), source: e })?;
    if raw.starts_with(&[0x1f, 0x8b]) {
        let mut out = Vec::new();
        flate2::read::GzDecoder::new(&raw[..])
            .take(MAX_IDX_BYTES + 1)
            .read_to_end(&mut out)
            .map_err(|e| fmt(path, format!("gzip stream is corrupt or truncated: {e}")))?;
        if out.len() as u64 > MAX_IDX_BYTES {
            return Err(fmt(path, format!("decompresses to more than {MAX_IDX_BYTES} bytes")));
        }
        Ok(out)
    } else {
        Ok(raw)
    }
}

/// Parse an IDX file of unsigned bytes with `dims` dimensions; returns the dimensions and data.
pub fn parse_idx_u8(bytes: &[u8], dims: usize, path: &Path) -> Result<(Vec<usize>, Vec<u8>), BackendError> {
    if bytes.len() < 4 {
        return Err(fmt(path, format!("truncated: {} bytes, an IDX header needs at least 4", bytes.len())));
    }
    if bytes[0] != 0 || bytes[1] != 0 {
        return Err(fmt(path, format!("magic: expected 0x0000 08 {dims:02x}, found {:02x}{:02x} {:02x} {:02x}", bytes[0], bytes[1], bytes[2], bytes[3])));
    }
    if bytes[2] != 0x08 {
        return Err(fmt(path, format!("element type: expected 0x08 (unsigned byte), found 0x{:02x}", bytes[2])));
    }
    if bytes[3] as usize != dims {
        return Err(fmt(path, format!("dimensions: expected {dims}, found {}", bytes[3])));
    }
    let head = 4 + 4 * dims;
    if bytes.len() < head {
        return Err(fmt(path, format!("truncated header: {} bytes, {dims} dimensions need {head}", bytes.len())));
    }
    let shape: Vec<usize> = (0..dims).map(|i| u32::from_be_bytes(bytes[4 + 4 * i..8 + 4 * i].try_into().expect("4 bytes")) as usize).collect();
    let n = shape
        .iter()
        .try_fold(1usize, |a, &d| a.checked_mul(d))
        .filter(|&n| n as u64 <= MAX_IDX_BYTES)
        .ok_or_else(|| fmt(path, format!("header sizes {shape:?} exceed {MAX_IDX_BYTES} bytes")))?;
    let body = &bytes[head..];
    if body.len() != n {
        return Err(fmt(path, format!("header sizes {shape:?} need {n} data bytes, the file has {}", body.len())));
    }
    Ok((shape, body.to_vec()))
}

/// Pad a 28×28 image to 32×32 with raw 0, then normalise: border −1.
pub fn preprocess_28(raw: &[u8], out: &mut Vec<f32>) {
    for r in 0..32 {
        for c in 0..32 {
            let v = if (2..30).contains(&r) && (2..30).contains(&c) { raw[(r - 2) * 28 + (c - 2)] } else { 0 };
            out.push(((v as f32 / 255.0) - 0.5) / 0.5);
        }
    }
}

/// Load an IDX image file and its label file.
pub fn load_idx(images: &Path, labels: &Path) -> Result<Dataset, BackendError> {
    let (ishape, ibytes) = parse_idx_u8(&read_maybe_gz(images)?, 3, images)?;
    if ishape[1] != 28 || ishape[2] != 28 {
        return Err(fmt(images, format!("image size: expected 28×28, found {}×{}", ishape[1], ishape[2])));
    }
    let (lshape, lbytes) = parse_idx_u8(&read_maybe_gz(labels)?, 1, labels)?;
    if lshape[0] != ishape[0] {
        return Err(fmt(labels, format!("count: {} labels for {} images in {}", lshape[0], ishape[0], images.display())));
    }
    if let Some(i) = lbytes.iter().position(|&l| l > 9) {
        return Err(fmt(labels, format!("label {i}: expected 0..=9, found {}", lbytes[i])));
    }
    let n = ishape[0];
    let mut out = Vec::with_capacity(n * 1024);
    for i in 0..n {
        preprocess_28(&ibytes[i * 784..(i + 1) * 784], &mut out);
    }
    Ok(Dataset { n, c: 1, images: out, labels: lbytes })
}

/// The dataset folders searched, in order: `--data DIR`, `$QCREEP_DATA`, `./data`, the Debian
/// path `/usr/share/datasets` (each with the dataset's name appended).
pub fn search_path(data: Option<&Path>) -> Vec<PathBuf> {
    let mut v = Vec::new();
    if let Some(d) = data {
        v.push(d.to_path_buf());
    }
    if let Some(d) = std::env::var_os("QCREEP_DATA") {
        v.push(PathBuf::from(d));
    }
    v.push(PathBuf::from("data"));
    v.push(PathBuf::from("/usr/share/datasets"));
    v
}

/// Find and load `mnist` or `fashion-mnist`, split `train` or `test`.
pub fn load(name: &str, split: &str, data: Option<&Path>) -> Result<Dataset, BackendError> {
    let prefix = match split {
        "train" => "train",
        "test" => "t10k",
        _ => return Err(BackendError::Format { path: split.into(), what: "split: expected train or test".into() }),
    };
    if name != "mnist" && name != "fashion-mnist" {
        return Err(BackendError::Format { path: name.into(), what: "dataset: expected mnist or fashion-mnist".into() });
    }
    let mut tried = Vec::new();
    for root in search_path(data) {
        let dir = root.join(name);
        for ext in ["", ".gz"] {
            let im = dir.join(format!("{prefix}-images-idx3-ubyte{ext}"));
            let lb = dir.join(format!("{prefix}-labels-idx1-ubyte{ext}"));
            if im.exists() && lb.exists() {
                return load_idx(&im, &lb);
            }
            tried.push(im.display().to_string());
        }
    }
    Err(BackendError::Format {
        path: name.into(),
        what: format!("not found; looked for {} (apt-get install dataset-fashion-mnist installs Fashion-MNIST under /usr/share/datasets)", tried.join(", ")),
    })
}
