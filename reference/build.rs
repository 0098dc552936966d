//! Links the system OpenBLAS, the LAPACK behind ndarray-linalg's `lax`.
//!
//! ndarray-linalg's `openblas-system` feature does the same through `openblas-src`, but
//! `openblas-src` asks for its default features, whose `rustls` pulls a build-time HTTPS client
//! (ureq 3, rustls with aws-lc-rs: aws-lc-sys compiles a C library) that a system build never
//! uses: ~150 s of a cold 2-core build. So ndarray-linalg is built without a backend feature and
//! this script emits what `openblas-src`'s does with `system` on Linux: the library directory that
//! `pkg-config` reports, if it reports one, and `-l openblas`.
use std::process::Command;

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=PKG_CONFIG_PATH");
    if let Ok(o) = Command::new("pkg-config").args(["--libs-only-L", "openblas"]).output() {
        if o.status.success() {
            for dir in String::from_utf8_lossy(&o.stdout).split_whitespace().filter_map(|f| f.strip_prefix("-L")) {
                println!("cargo:rustc-link-search=native={dir}");
            }
        }
    }
    println!("cargo:rustc-link-lib=dylib=openblas");
}
