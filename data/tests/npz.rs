//! `.npy` parsing on well-formed and malformed records: every malformed one is an error that
//! names what was expected, none panics or allocates from an unchecked header.
use qcreep_data::npz::{NpyArray, NpyData, encode_npy, parse_npy};

fn header(descr: &str, fortran: bool, shape: &str, body: &[u8]) -> Vec<u8> {
    let h = format!("{{'descr': '{descr}', 'fortran_order': {}, 'shape': {shape}, }}\n", if fortran { "True" } else { "False" });
    let mut v = b"\x93NUMPY\x01\x00".to_vec();
    v.extend_from_slice(&(h.len() as u16).to_le_bytes());
    v.extend_from_slice(h.as_bytes());
    v.extend_from_slice(body);
    v
}

#[test]
fn roundtrip_real_complex_int() {
    for a in [
        NpyArray { shape: vec![2, 3], data: NpyData::Real(vec![1.0, -2.0, 3.5, 0.0, 1e-300, 7.0]) },
        NpyArray { shape: vec![2], data: NpyData::Complex(vec![1.0, 2.0], vec![-3.0, 4.0]) },
        NpyArray { shape: vec![], data: NpyData::Int(vec![42]) },
    ] {
        let bytes = encode_npy(&a);
        let (b, used) = parse_npy(&bytes, "t").unwrap();
        assert_eq!(used, bytes.len());
        assert_eq!(a, b);
    }
}

#[test]
fn fortran_order_and_f32_are_converted() {
    // [[1, 2, 3], [4, 5, 6]] in Fortran order is 1, 4, 2, 5, 3, 6.
    let body: Vec<u8> = [1f32, 4., 2., 5., 3., 6.].iter().flat_map(|x| x.to_le_bytes()).collect();
    let (a, _) = parse_npy(&header("<f4", true, "(2, 3)", &body), "t").unwrap();
    assert_eq!(a.data, NpyData::Real(vec![1., 2., 3., 4., 5., 6.]));
}

#[test]
fn malformed_records_are_errors_naming_the_problem() {
    let cases: Vec<(Vec<u8>, &str)> = vec![
        (b"\x93NUMPX\x01\x00\x00\x00".to_vec(), "magic"),
        (b"\x93NU".to_vec(), "magic"),
        (header("<f8", false, "(4,)", &[0u8; 16]), "data truncated"),
        (header("<f8", false, "(4294967296, 4294967296)", &[]), "more than"),
        (header("<f8", false, "(18446744073709551615, 3)", &[]), "more than"),
        (header(">f8", false, "(1,)", &[0u8; 8]), "big-endian"),
        (header("<U4", false, "(1,)", &[0u8; 16]), "not supported"),
        (header("<f8", false, "(a, b)", &[]), "shape"),
        ({
            let mut v = header("<f8", false, "(1,)", &[0u8; 8]);
            v[8] = 0xff;
            v[9] = 0xff;
            v
        }, "runs past the end"),
        ({
            let mut v = header("<f8", false, "(1,)", &[0u8; 8]);
            v[6] = 9;
            v
        }, "version"),
    ];
    let n = cases.len();
    let mut failures = Vec::new();
    for (bytes, needle) in cases {
        match parse_npy(&bytes, "bad.npy") {
            Ok(_) => failures.push(format!("{needle}: parsed")),
            Err(e) if !e.to_string().contains(needle) || !e.to_string().starts_with("bad.npy") => failures.push(format!("{needle}: message {e}")),
            Err(_) => {}
        }
    }
    assert!(failures.is_empty(), "{} of {n}: {failures:#?}", failures.len());
}

#[test]
fn a_descr_starting_with_a_multibyte_character_is_an_error_not_a_panic() {
    // Found by `tests/fuzz.rs` (npy_records, 300,000 cases): `'descr': '\u{80}<i8'` used to
    // panic in `str::split_at(1)`.
    let h = "{'descr': '\u{80}<i8', 'fortran_order': False, 'shape': (), }";
    let mut b = b"\x93NUMPY\x01\x00".to_vec();
    b.extend_from_slice(&(h.len() as u16).to_le_bytes());
    b.extend_from_slice(h.as_bytes());
    b.extend_from_slice(&7i64.to_le_bytes());
    let e = qcreep_data::npz::parse_npy(&b, "x.npy").unwrap_err().to_string();
    assert!(e.contains("x.npy") && e.contains("not supported"), "{e}");
}
