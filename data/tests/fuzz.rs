//! Fuzzing every parser with proptest (cargo-fuzz needs a nightly toolchain, which these machines
//! cannot fetch): arbitrary bytes, and mutations (truncation, byte overwrites, insertions,
//! header-field rewrites) of valid files built here. Each input must give `Ok` or an `Err` whose
//! message names the file; a panic, an abort or an allocation sized by an unchecked header fails.
//!
//! Cases per target: `QCREEP_FUZZ_CASES` (default 10,000; CI runs the default). A failing input is
//! written by proptest to `backends/proptest-regressions/fuzz.txt`, which is committed and
//! replayed first.
use proptest::prelude::*;
use qcreep_data::datasets::{gunzip_maybe, parse_cifar, parse_csv, parse_idx_u8};
use qcreep_data::interop::parse_eqx;
use qcreep_data::npz::{NpyArray, NpyData, Width, encode_npy, encode_npz, parse_npy, parse_npz};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

fn cases() -> u32 {
    std::env::var("QCREEP_FUZZ_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(10_000)
}

fn cfg() -> ProptestConfig {
    ProptestConfig { cases: cases(), failure_persistence: Some(Box::new(proptest::test_runner::FileFailurePersistence::Direct("proptest-regressions/fuzz.txt"))), ..ProptestConfig::default() }
}

const NAME: &str = "fuzz.input";

fn names_file<T>(r: Result<T, qcreep_data::DataError>) -> Result<(), TestCaseError> {
    if let Err(e) = r {
        prop_assert!(e.to_string().contains(NAME), "error does not name the file: {e}");
    }
    Ok(())
}

/// A mutation of a valid seed.
#[derive(Debug, Clone)]
enum Mutation {
    Truncate(usize),
    Overwrite(usize, u8),
    Insert(usize, Vec<u8>),
    /// Overwrite 4 bytes (a length or dimension field) with a big-endian / little-endian value.
    Field(usize, u32),
}

fn mutation() -> impl Strategy<Value = Vec<Mutation>> {
    let one = prop_oneof![
        any::<usize>().prop_map(Mutation::Truncate),
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Mutation::Overwrite(i, b)),
        (any::<usize>(), proptest::collection::vec(any::<u8>(), 1..16)).prop_map(|(i, v)| Mutation::Insert(i, v)),
        (any::<usize>(), prop_oneof![Just(0u32), Just(1), Just(u32::MAX), Just(0x7fff_ffff), any::<u32>()]).prop_map(|(i, v)| Mutation::Field(i, v)),
    ];
    proptest::collection::vec(one, 1..4)
}

fn apply(seed: &[u8], ms: &[Mutation]) -> Vec<u8> {
    let mut v = seed.to_vec();
    for m in ms {
        let n = v.len().max(1);
        match m {
            Mutation::Truncate(i) => v.truncate(i % n),
            Mutation::Overwrite(i, b) if !v.is_empty() => v[i % n] = *b,
            Mutation::Insert(i, bytes) => {
                let at = i % (v.len() + 1);
                v.splice(at..at, bytes.iter().copied());
            }
            Mutation::Field(i, x) if v.len() >= 4 => {
                let at = (i % (v.len() - 3)) & !3;
                let b = if i % 2 == 0 { x.to_be_bytes() } else { x.to_le_bytes() };
                v[at..at + 4].copy_from_slice(&b);
            }
            _ => {}
        }
    }
    v
}

fn idx_seed(dims: &[u32]) -> Vec<u8> {
    let mut v = vec![0, 0, 8, dims.len() as u8];
    for d in dims {
        v.extend_from_slice(&d.to_be_bytes());
    }
    v.extend((0..dims.iter().product::<u32>()).map(|i| (i % 256) as u8));
    v
}

fn csv_seed() -> Vec<u8> {
    (0..3).map(|r| format!("{r},{}\n", (0..784).map(|i| ((i + r) % 256).to_string()).collect::<Vec<_>>().join(","))).collect::<String>().into_bytes()
}

fn npy(shape: Vec<usize>, data: NpyData) -> NpyArray {
    NpyArray { shape, data }
}

fn eqx_seed() -> Vec<u8> {
    // A level-0 checkpoint with the real record order but the head shrunk is still a valid
    // *parse* target; the full shapes make the seed 1 MB, so the level-0 convs and a real head.
    let mut v = Vec::new();
    let i = |x: i64| npy(vec![], NpyData::Int(vec![x]));
    v.extend(encode_npy(&i(0)));
    v.extend(encode_npy(&npy(vec![32, 1, 3, 3], NpyData::Real(vec![0.1; 288]))));
    v.extend(encode_npy(&npy(vec![32, 1, 1], NpyData::Real(vec![0.0; 32]))));
    v.extend(encode_npy(&npy(vec![16, 32, 3, 3], NpyData::Real(vec![0.1; 4608]))));
    v.extend(encode_npy(&npy(vec![16, 1, 1], NpyData::Real(vec![0.0; 16]))));
    v.extend(encode_npy(&npy(vec![10, 12544], NpyData::Real(vec![0.01; 125440]))));
    v.extend(encode_npy(&npy(vec![10], NpyData::Real(vec![0.0; 10]))));
    v
}

fn npz_seed() -> &'static [u8] {
    static SEED: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    SEED.get_or_init(|| {
        let mut a = BTreeMap::new();
        a.insert("images".to_string(), npy(vec![2, 1, 4], NpyData::Real(vec![0.5; 8])));
        a.insert("labels".to_string(), npy(vec![2], NpyData::Int(vec![3, 9])));
        a.insert("z".to_string(), npy(vec![3], NpyData::Complex(vec![1.0; 3], vec![-1.0; 3])));
        encode_npz(&a, Width::F64, "seed").unwrap()
    })
}

fn eqx_seed_cached() -> &'static [u8] {
    static SEED: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    SEED.get_or_init(eqx_seed)
}

fn gz(bytes: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    e.write_all(bytes).unwrap();
    e.finish().unwrap()
}

proptest! {
    #![proptest_config(cfg())]

    #[test]
    fn idx(seed in prop_oneof![Just(idx_seed(&[3, 28, 28])), Just(idx_seed(&[5])), Just(idx_seed(&[2, 3, 4]))], ms in mutation(), dims in 1usize..4) {
        names_file(parse_idx_u8(&apply(&seed, &ms), dims, Path::new(NAME)))?;
    }

    #[test]
    fn idx_gzip(ms in mutation()) {
        let seed = gz(&idx_seed(&[2, 28, 28]));
        names_file(gunzip_maybe(apply(&seed, &ms), Path::new(NAME)).and_then(|b| parse_idx_u8(&b, 3, Path::new(NAME))))?;
    }

    #[test]
    fn csv(ms in mutation(), last in any::<bool>()) {
        names_file(parse_csv(&apply(&csv_seed(), &ms), last, Path::new(NAME)))?;
    }

    #[test]
    fn cifar(records in 1usize..3, ms in mutation()) {
        let seed: Vec<u8> = (0..records * 3073).map(|i| if i % 3073 == 0 { (i / 3073 % 10) as u8 } else { (i % 256) as u8 }).collect();
        let (mut im, mut lb) = (Vec::new(), Vec::new());
        names_file(parse_cifar(&apply(&seed, &ms), Path::new(NAME), &mut im, &mut lb))?;
    }

    #[test]
    fn npy_records(ms in mutation(), which in 0usize..4) {
        let seeds = [
            npy(vec![3, 4], NpyData::Real((0..12).map(f64::from).collect())),
            npy(vec![2], NpyData::Complex(vec![1.0, 2.0], vec![0.5, -0.5])),
            npy(vec![], NpyData::Int(vec![7])),
            npy(vec![0, 5], NpyData::Real(vec![])),
        ];
        names_file(parse_npy(&apply(&encode_npy(&seeds[which]), &ms), NAME))?;
    }

    #[test]
    fn npz(ms in mutation()) {
        names_file(parse_npz(&apply(npz_seed(), &ms), NAME))?;
    }

    #[test]
    fn eqx(ms in mutation()) {
        names_file(parse_eqx(&apply(eqx_seed_cached(), &ms), Path::new(NAME)))?;
    }

    #[test]
    fn arbitrary_bytes_everywhere(bytes in proptest::collection::vec(any::<u8>(), 0..4096)) {
        let p = Path::new(NAME);
        names_file(parse_idx_u8(&bytes, 3, p))?;
        names_file(parse_csv(&bytes, false, p))?;
        names_file(parse_npy(&bytes, NAME))?;
        names_file(parse_npz(&bytes, NAME))?;
        names_file(parse_eqx(&bytes, p))?;
        names_file(gunzip_maybe(bytes.clone(), p))?;
        let (mut im, mut lb) = (Vec::new(), Vec::new());
        names_file(parse_cifar(&bytes, p, &mut im, &mut lb))?;
    }
}

#[test]
fn the_seeds_themselves_parse() {
    let p = Path::new(NAME);
    assert!(parse_idx_u8(&idx_seed(&[3, 28, 28]), 3, p).is_ok());
    assert!(parse_csv(&csv_seed(), false, p).is_ok());
    assert!(parse_npz(npz_seed(), NAME).is_ok());
    assert_eq!(parse_eqx(eqx_seed_cached(), p).unwrap().0, 0);
    assert!(gunzip_maybe(gz(b"abc"), p).is_ok());
}
