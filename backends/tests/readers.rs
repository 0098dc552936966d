//! IDX and `.eqx` readers on malformed files: each is an error naming the file and what was
//! expected, never a panic or an allocation sized by an unchecked header.
use qcreep_backends::data::{load_idx, parse_idx_u8};
use qcreep_backends::interop::read_eqx;
use qcreep_backends::npz::{NpyArray, NpyData, encode_npy};
use std::path::Path;

fn idx(dims: &[u32], body: &[u8]) -> Vec<u8> {
    let mut v = vec![0, 0, 8, dims.len() as u8];
    for d in dims {
        v.extend_from_slice(&d.to_be_bytes());
    }
    v.extend_from_slice(body);
    v
}

#[test]
fn idx_headers_are_checked_against_the_file() {
    let p = Path::new("x.idx");
    let cases: Vec<(Vec<u8>, usize, &str)> = vec![
        (vec![0, 0], 3, "truncated"),
        (vec![1, 0, 8, 3], 3, "magic"),
        (vec![0, 0, 9, 3, 0, 0, 0, 1], 3, "element type"),
        (idx(&[1, 28, 28], &[0; 784]), 1, "dimensions: expected 1, found 3"),
        (idx(&[2, 28, 28], &[0; 784]), 3, "need 1568 data bytes, the file has 784"),
        (idx(&[u32::MAX, u32::MAX, u32::MAX], &[]), 3, "exceed"),
        (vec![0, 0, 8, 3, 0, 0], 3, "truncated header"),
    ];
    let n = cases.len();
    let mut failures = Vec::new();
    for (bytes, dims, needle) in cases {
        match parse_idx_u8(&bytes, dims, p) {
            Ok(_) => failures.push(format!("{needle}: parsed")),
            Err(e) if !e.to_string().contains(needle) || !e.to_string().starts_with("x.idx") => failures.push(format!("{needle}: {e}")),
            Err(_) => {}
        }
    }
    assert!(failures.is_empty(), "{} of {n}: {failures:#?}", failures.len());
}

#[test]
fn idx_pairs_preprocess_with_a_minus_one_border_and_check_labels() {
    let d = std::env::temp_dir().join(format!("qcreep-idx-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let im = d.join("im");
    let lb = d.join("lb");
    std::fs::write(&im, idx(&[1, 28, 28], &[255; 784])).unwrap();
    std::fs::write(&lb, idx(&[1], &[7])).unwrap();
    let ds = load_idx(&im, &lb).unwrap();
    assert_eq!((ds.n, ds.c, ds.images.len()), (1, 1, 1024));
    assert_eq!(ds.images[0], -1.0, "border pixel: raw 0 padded before normalisation");
    assert_eq!(ds.images[2 * 32 + 2], 1.0, "interior pixel 255 → 1");
    std::fs::write(&lb, idx(&[1], &[10])).unwrap();
    assert!(load_idx(&im, &lb).unwrap_err().to_string().contains("expected 0..=9, found 10"));
    std::fs::write(&lb, idx(&[2], &[1, 2])).unwrap();
    assert!(load_idx(&im, &lb).unwrap_err().to_string().contains("2 labels for 1 images"));
    // A gzip stream cut in half.
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    std::io::Write::write_all(&mut gz, &idx(&[1, 28, 28], &[3; 784])).unwrap();
    let gz = gz.finish().unwrap();
    std::fs::write(&im, &gz[..gz.len() / 2]).unwrap();
    std::fs::write(&lb, idx(&[1], &[1])).unwrap();
    let e = load_idx(&im, &lb).unwrap_err().to_string();
    // Either the decoder notices the missing trailer, or the header sizes disagree with the data.
    assert!(e.contains("gzip stream is corrupt or truncated") || e.contains("data bytes"), "{e}");
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn eqx_of_another_shape_is_rejected_with_the_record() {
    let d = std::env::temp_dir().join(format!("qcreep-eqx-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let rec = |shape: Vec<usize>, data: NpyData| encode_npy(&NpyArray { shape, data });
    let mut bytes = rec(vec![], NpyData::Int(vec![0]));
    bytes.extend(rec(vec![32, 1, 3, 3], NpyData::Real(vec![0.0; 288])));
    bytes.extend(rec(vec![32, 1, 1], NpyData::Real(vec![0.0; 32])));
    bytes.extend(rec(vec![16, 32, 3, 3], NpyData::Real(vec![0.0; 4608])));
    bytes.extend(rec(vec![16, 1, 1], NpyData::Real(vec![0.0; 16])));
    bytes.extend(rec(vec![10, 100], NpyData::Real(vec![0.0; 1000])));
    let p = d.join("bad.eqx");
    std::fs::write(&p, &bytes).unwrap();
    let e = read_eqx(&p).unwrap_err().to_string();
    assert!(e.contains("bad.eqx") && e.contains("expected shape [10, 12544], found [10, 100]"), "{e}");
    std::fs::write(&p, &bytes[..bytes.len() - 10]).unwrap();
    let e = read_eqx(&p).unwrap_err().to_string();
    assert!(e.contains("data truncated"), "{e}");
    std::fs::remove_dir_all(&d).unwrap();
}
