//! `qcreep data fetch`: download the official dataset files into the data folder, verifying each
//! against a pinned SHA-256 before it is given its final name. This is the only code in qcreep
//! that touches the network.
//!
//! A download streams into `DIR/.<file>.part-<pid>` while it is hashed, capped at the expected
//! size; on a size or digest mismatch the partial file is deleted and nothing is left behind.
//! A file already present with the right digest is kept. CIFAR-10 comes as one archive,
//! verified first, then its six `.bin` batches are extracted (each written atomically) and the
//! archive is removed.
use crate::DataError;
use sha2::{Digest, Sha256};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// One file to download.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Resource {
    /// File name in the dataset folder.
    pub file: String,
    /// Where the official copy lives.
    pub url: String,
    /// Its SHA-256, lowercase hex.
    pub sha256: String,
    /// Its size in bytes.
    pub bytes: u64,
}

fn r(file: &str, base: &str, sha256: &str, bytes: u64) -> Resource {
    Resource { file: file.into(), url: format!("{base}{file}"), sha256: sha256.into(), bytes }
}

/// The official files of a dataset, with their pinned digests (the same digests torchvision,
/// TensorFlow Datasets and the datasets' own pages give).
pub fn catalogue(name: &str) -> Result<Vec<Resource>, DataError> {
    const MNIST: &str = "https://ossci-datasets.s3.amazonaws.com/mnist/";
    const FASHION: &str = "http://fashion-mnist.s3-website.eu-central-1.amazonaws.com/";
    match name {
        "mnist" => Ok(vec![
            r("train-images-idx3-ubyte.gz", MNIST, "440fcabf73cc546fa21475e81ea370265605f56be210a4024d2ca8f203523609", 9_912_422),
            r("train-labels-idx1-ubyte.gz", MNIST, "3552534a0a558bbed6aed32b30c495cca23d567ec52cac8be1a0730e8010255c", 28_881),
            r("t10k-images-idx3-ubyte.gz", MNIST, "8d422c7b0a1c1c79245a5bcf07fe86e33eeafee792b84584aec276f5a2dbc4e6", 1_648_877),
            r("t10k-labels-idx1-ubyte.gz", MNIST, "f7ae60f92e00ec6debd23a6088c31dbd2371eca3ffa0defaefb259924204aec6", 4_542),
        ]),
        "fashion-mnist" => Ok(vec![
            r("train-images-idx3-ubyte.gz", FASHION, "3aede38d61863908ad78613f6a32ed271626dd12800ba2636569512369268a84", 26_421_880),
            r("train-labels-idx1-ubyte.gz", FASHION, "a04f17134ac03560a47e3764e11b92fc97de4d1bfaf8ba1a3aa29af54cc90845", 29_515),
            r("t10k-images-idx3-ubyte.gz", FASHION, "346e55b948d973a97e58d2351dde16a484bd415d4595297633bb08f03db6a073", 4_422_102),
            r("t10k-labels-idx1-ubyte.gz", FASHION, "67da17c76eaffca5446c3361aaab5c3cd6d1c2608764d35dfb1850b086bf8dd5", 5_148),
        ]),
        "cifar10" => Ok(vec![r(
            "cifar-10-binary.tar.gz",
            "https://www.cs.toronto.edu/~kriz/",
            "c4a38c50a1bc5f3a1c5537f2155ab9d68f9f25eb1ed8d9ddda3db29a59bca1dd",
            170_052_171,
        )]),
        _ => Err(DataError::format(name, format!("dataset: expected one of {}", crate::datasets::DATASETS.join(", ")))),
    }
}

/// `qcreep data fetch NAME`: the dataset's official files into `root/NAME`, verified; for
/// CIFAR-10 the extracted batches. Returns the final paths.
pub fn fetch_dataset(name: &str, root: &Path, mirror: Option<&str>, progress: &mut dyn FnMut(&str, u64, u64)) -> Result<Vec<PathBuf>, DataError> {
    let dir = root.join(name);
    let paths = fetch(&catalogue(name)?, &dir, mirror, progress)?;
    if name == "cifar10" { extract_cifar(&paths[0], &dir) } else { Ok(paths) }
}

/// SHA-256 of a file, lowercase hex.
pub fn sha256_file(path: &Path) -> Result<String, DataError> {
    let mut f = std::fs::File::open(path).map_err(|e| DataError::io(path.display(), e))?;
    let mut h = Sha256::new();
    std::io::copy(&mut f, &mut h).map_err(|e| DataError::io(path.display(), e))?;
    Ok(hex(&h.finalize()))
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

/// Download `res` into `dir`, replacing each URL's folder by `mirror` when given. Returns the
/// final paths. `progress(file, done_bytes, total_bytes)` is called as bytes arrive.
pub fn fetch(res: &[Resource], dir: &Path, mirror: Option<&str>, progress: &mut dyn FnMut(&str, u64, u64)) -> Result<Vec<PathBuf>, DataError> {
    std::fs::create_dir_all(dir).map_err(|e| DataError::io(dir.display(), e))?;
    qcreep_reports::check_writable(&dir.join("download"))?;
    let agent = ureq::AgentBuilder::new().timeout_connect(std::time::Duration::from_secs(30)).timeout_read(std::time::Duration::from_secs(60)).build();
    let mut out = Vec::new();
    for r in res {
        let dest = dir.join(&r.file);
        if dest.is_file() && sha256_file(&dest)? == r.sha256 {
            progress(&r.file, r.bytes, r.bytes);
            out.push(dest);
            continue;
        }
        let url = match mirror {
            Some(m) => format!("{}/{}", m.trim_end_matches('/'), r.file),
            None => r.url.clone(),
        };
        let tmp = dir.join(format!(".{}.part-{}", r.file, std::process::id()));
        let res = download(&agent, &url, &tmp, r, progress).and_then(|()| std::fs::rename(&tmp, &dest).map_err(|e| DataError::io(dest.display(), e)));
        if let Err(e) = res {
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
        out.push(dest);
    }
    Ok(out)
}

fn download(agent: &ureq::Agent, url: &str, tmp: &Path, r: &Resource, progress: &mut dyn FnMut(&str, u64, u64)) -> Result<(), DataError> {
    let resp = agent.get(url).call().map_err(|e| match e {
        ureq::Error::Status(code, _) => DataError::format(url, format!("HTTP status {code}")),
        other => DataError::format(url, format!("download failed: {other}")),
    })?;
    let mut body = resp.into_reader().take(r.bytes + 1);
    let mut f = std::fs::File::create(tmp).map_err(|e| DataError::io(tmp.display(), e))?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    let mut done = 0u64;
    loop {
        let n = body.read(&mut buf).map_err(|e| DataError::format(url, format!("download interrupted after {done} bytes: {e}")))?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
        f.write_all(&buf[..n]).map_err(|e| DataError::io(tmp.display(), e))?;
        done += n as u64;
        progress(&r.file, done, r.bytes);
    }
    f.sync_all().map_err(|e| DataError::io(tmp.display(), e))?;
    if done != r.bytes {
        let found = if done > r.bytes { format!("more than {}", r.bytes) } else { done.to_string() };
        return Err(DataError::format(url, format!("size: expected {} bytes, received {found}; nothing was kept", r.bytes)));
    }
    let got = hex(&h.finalize());
    if got != r.sha256 {
        return Err(DataError::Checksum { url: url.into(), expected: r.sha256.clone(), found: got });
    }
    Ok(())
}

/// Extract the CIFAR-10 batches (`cifar-10-batches-bin/*.bin`) from the verified archive into
/// `dir`, each atomically, then remove the archive.
pub fn extract_cifar(archive: &Path, dir: &Path) -> Result<Vec<PathBuf>, DataError> {
    let f = std::fs::File::open(archive).map_err(|e| DataError::io(archive.display(), e))?;
    let mut tar = tar::Archive::new(flate2::read::GzDecoder::new(f));
    let bad = |e: std::io::Error| DataError::format(archive.display(), format!("not a readable tar.gz: {e}"));
    let mut out = Vec::new();
    for entry in tar.entries().map_err(bad)? {
        let mut entry = entry.map_err(bad)?;
        let path = entry.path().map_err(bad)?.into_owned();
        let Some(name) = path.file_name().and_then(|n| n.to_str()).map(str::to_string) else { continue };
        if !name.ends_with(".bin") || entry.size() > 64 << 20 {
            continue;
        }
        let mut bytes = Vec::with_capacity(entry.size() as usize);
        entry.read_to_end(&mut bytes).map_err(bad)?;
        let dest = dir.join(&name);
        qcreep_reports::write_atomic(&dest, &bytes)?;
        out.push(dest);
    }
    let want = ["data_batch_1.bin", "data_batch_2.bin", "data_batch_3.bin", "data_batch_4.bin", "data_batch_5.bin", "test_batch.bin"];
    if let Some(missing) = want.iter().find(|w| !out.iter().any(|p| p.file_name().is_some_and(|n| n == **w))) {
        return Err(DataError::format(archive.display(), format!("archive has no {missing}")));
    }
    let _ = std::fs::remove_file(archive);
    Ok(out)
}
