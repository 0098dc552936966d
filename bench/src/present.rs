//! What a counted workload sees of the machine, and how the counted suite fixes it.
//!
//! An instruction count is a property of the code *and* of what the code learns about the host at
//! run time. Under valgrind the CPUID is valgrind's own (a fixed model per valgrind version and
//! host class: AVX2 at most, no AVX-512), but three of our dependencies size their matrix
//! blocking from the host's cache hierarchy, read from `/sys/devices/system/cpu/cpu*/cache`:
//! `gemm-common` 0.19 (burn-flex's matmul), `gemm-common` 0.18 and `private-gemm-x86` (faer's).
//! A different L1/L2/L3 changes the blocking and so the instructions of every product: the same
//! revision counted on an AVX-512 EPYC and on an AVX2 EPYC differed by up to +65% (`expm.su4`),
//! while our own kernels (`eigh.*`, `hostdru`) agreed to 0.001% (docs: the performance log).
//!
//! [`Presentation::Fixed`] (the default) therefore runs every counted child in a mount namespace
//! of its own with a generated sysfs tree bind-mounted over `/sys/devices/system/cpu`
//! ([`FIXED_CACHES`]: [`FIXED_CPUS`] CPUs, L1d 32 KiB, L2 512 KiB, L3 16 MiB), and pins it to that
//! many CPUs, so that `std::thread::available_parallelism` and glibc's CPU count agree on every
//! host that has them (a host with fewer shows fewer: another signature, refused by the gate). With root it
//! is a plain mount namespace (`unshare(CLONE_NEWNS)`); without, a user namespace as well, where
//! the kernel allows unprivileged ones. Where neither is possible the counting stops with an error
//! that says so; [`Presentation::Host`] then counts with the host's own hierarchy.
//!
//! What the children actually saw is not assumed: [`probe`] runs under valgrind in the same
//! presentation and reports the CPUID vendor, brand and vector extensions and the cache
//! hierarchy as both `gemm-common` versions parsed it ([`Presented`]). Its
//! [`Presented::signature`] goes into every counts report and history record, and the gate
//! compares only counts of the same signature (`crate::history`): like with like, or a loud
//! refusal.
//!
//! The namespace is set up between `fork` and `exec` (`CommandExt::pre_exec`), which needs
//! `unsafe`: this module is the crate's only exception to `deny(unsafe_code)`. Everything the
//! child does there is a raw system call on buffers prepared before the fork (no allocation, no
//! lock), as `pre_exec`'s contract asks of a multi-threaded parent.
#![allow(unsafe_code)]

use crate::BenchError;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::process::Command;

/// How the counted children see the machine's CPU.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Presentation {
    /// [`FIXED_CPUS`] CPUs and [`FIXED_CACHES`], the same on every host (a mount namespace per child).
    #[default]
    Fixed,
    /// The host's own sysfs and CPUs: counts comparable only with the same host's.
    Host,
}

impl std::str::FromStr for Presentation {
    type Err = BenchError;
    fn from_str(s: &str) -> Result<Self, BenchError> {
        match s {
            "fixed" => Ok(Self::Fixed),
            "host" => Ok(Self::Host),
            _ => Err(BenchError::Config { what: format!("presentation: expected fixed or host, found {s:?}") }),
        }
    }
}

impl std::fmt::Display for Presentation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Fixed => "fixed",
            Self::Host => "host",
        })
    }
}

/// One data (or unified) cache level as sysfs describes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct CacheLevel {
    /// 1, 2 or 3.
    pub level: u8,
    /// Size in bytes (of one instance, as `gemm` divides it among the CPUs sharing it).
    pub bytes: usize,
    /// Ways of associativity.
    pub ways: usize,
    /// Line size in bytes.
    pub line: usize,
}

/// The hierarchy every counted child sees under [`Presentation::Fixed`]: a common x86 server
/// core's (L1d 32 KiB 8-way, L2 512 KiB 8-way, L3 16 MiB 16-way, 64-byte lines). Any fixed
/// choice makes counts host-independent; changing it changes every count, so it is a new
/// presentation (a new signature, a new baseline).
pub const FIXED_CACHES: [CacheLevel; 3] = [
    CacheLevel { level: 1, bytes: 32 << 10, ways: 8, line: 64 },
    CacheLevel { level: 2, bytes: 512 << 10, ways: 8, line: 64 },
    CacheLevel { level: 3, bytes: 16 << 20, ways: 16, line: 64 },
];

/// The CPUs a counted child sees and runs on. Two, not one: pinned to a single CPU,
/// `step.level2`'s count spread 0.23–0.31% over identical runs (8 and 3 runs), against
/// 0.05–0.10% on two (6 and 3 runs; 2026-12-21, bench/README.md); and two-core machines are this
/// project's CI.
pub const FIXED_CPUS: usize = 2;

/// The mount point the presentation replaces.
pub const SYSFS_CPU: &str = "/sys/devices/system/cpu";

fn io(p: &Path, e: std::io::Error) -> BenchError {
    BenchError::Io { path: p.display().to_string(), source: e }
}

fn size_text(bytes: usize) -> String {
    if bytes % (1 << 20) == 0 { format!("{}M", bytes >> 20) } else if bytes % (1 << 10) == 0 { format!("{}K", bytes >> 10) } else { bytes.to_string() }
}

/// Write a sysfs-shaped CPU tree for `cpus` CPUs with these data caches each under `dir` (what is
/// bind-mounted over [`SYSFS_CPU`]): `online`, `possible`, `present` and
/// `cpuN/cache/index*/{level,type,size,ways_of_associativity,coherency_line_size,
/// number_of_sets,shared_cpu_list}`, an L1 instruction cache beside the data caches as on real
/// hardware, L1 and L2 private, L3 shared. Tests use it to give a child a different "host".
pub fn write_sysfs_tree(dir: &Path, caches: &[CacheLevel], cpus: usize) -> Result<(), BenchError> {
    let cpus = cpus.max(1);
    let all = if cpus == 1 { "0".to_string() } else { format!("0-{}", cpus - 1) };
    let _ = std::fs::remove_dir_all(dir);
    let w = |p: &Path, text: &str| std::fs::write(p, format!("{text}\n")).map_err(|e| io(p, e));
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    for f in ["online", "possible", "present"] {
        w(&dir.join(f), &all)?;
    }
    let mut entries: Vec<(CacheLevel, &str)> = Vec::new();
    for c in caches {
        if c.level == 1 {
            entries.push((*c, "Data"));
            entries.push((*c, "Instruction"));
        } else {
            entries.push((*c, "Unified"));
        }
    }
    for cpu in 0..cpus {
        for (i, (c, kind)) in entries.iter().enumerate() {
            let d = dir.join(format!("cpu{cpu}/cache")).join(format!("index{i}"));
            std::fs::create_dir_all(&d).map_err(|e| io(&d, e))?;
            w(&d.join("level"), &c.level.to_string())?;
            w(&d.join("type"), kind)?;
            w(&d.join("size"), &size_text(c.bytes))?;
            w(&d.join("ways_of_associativity"), &c.ways.to_string())?;
            w(&d.join("coherency_line_size"), &c.line.to_string())?;
            w(&d.join("number_of_sets"), &(c.bytes / (c.ways * c.line).max(1)).to_string())?;
            w(&d.join("shared_cpu_list"), &if c.level == 3 { all.clone() } else { cpu.to_string() })?;
        }
    }
    Ok(())
}

/// What a counted child saw of the CPU, reported by the child itself ([`probe`] under valgrind).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Presented {
    /// How it was presented.
    pub mode: Presentation,
    /// CPUID vendor and brand string (valgrind's model under valgrind).
    pub cpu: String,
    /// The vector extensions CPUID reports, of those the kernels dispatch on.
    pub features: Vec<String>,
    /// `std::thread::available_parallelism`.
    pub cpus: usize,
    /// The data caches as `gemm-common` 0.19 (burn-flex's matmul) parsed them.
    pub gemm_019: Vec<CacheLevel>,
    /// The data caches as `gemm-common` 0.18 (faer's matmul) parsed them.
    pub gemm_018: Vec<CacheLevel>,
}

impl Presented {
    /// The comparable part, one line: CPU, extensions, CPUs and the caches gemm sees. Two counts
    /// are compared only when their signatures are equal.
    pub fn signature(&self) -> String {
        let caches = |v: &[CacheLevel]| v.iter().map(|c| format!("L{} {} {}-way", c.level, size_text(c.bytes), c.ways)).collect::<Vec<_>>().join(", ");
        let line = self.gemm_019.first().map(|c| c.line).unwrap_or(0);
        let gemm = if self.gemm_019 == self.gemm_018 { caches(&self.gemm_019) } else { format!("flex's gemm {}; faer's gemm {}", caches(&self.gemm_019), caches(&self.gemm_018)) };
        format!("{} [{}], {} CPU{}, caches {gemm} ({line} B lines)", self.cpu, self.features.join(" "), self.cpus, if self.cpus == 1 { "" } else { "s" })
    }
}

fn gemm_levels(info: [(usize, usize, usize); 3]) -> Vec<CacheLevel> {
    info.iter().enumerate().map(|(i, &(bytes, ways, line))| CacheLevel { level: i as u8 + 1, bytes, ways, line }).collect()
}

/// What this process sees: CPUID, extensions, CPUs and both gemm versions' cache hierarchy
/// (the hidden `qcreep bench count --probe`, run under valgrind by [`probe`]).
pub fn observe(mode: Presentation) -> Presented {
    let g19 = *gemm_common_019::cache::CACHE_INFO;
    let g18 = *gemm_common_018::cache::CACHE_INFO;
    Presented {
        mode,
        cpu: cpu_identity(),
        features: features(),
        cpus: std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        gemm_019: gemm_levels(g19.map(|c| (c.cache_bytes, c.associativity, c.cache_line_bytes))),
        gemm_018: gemm_levels(g18.map(|c| (c.cache_bytes, c.associativity, c.cache_line_bytes))),
    }
}

#[cfg(target_arch = "x86_64")]
fn cpu_identity() -> String {
    use std::arch::x86_64::__cpuid;
    let regs = |leaf: u32| {
        // CPUID exists on every x86-64 CPU (safe since Rust 1.87); leaves above the maximum
        // return zeros.
        let r = __cpuid(leaf);
        [r.eax, r.ebx, r.ecx, r.edx]
    };
    let bytes = |words: &[u32]| words.iter().flat_map(|w| w.to_le_bytes()).collect::<Vec<u8>>();
    let v = regs(0);
    let vendor = String::from_utf8_lossy(&bytes(&[v[1], v[3], v[2]])).to_string();
    let brand = if regs(0x8000_0000)[0] >= 0x8000_0004 {
        let b: Vec<u8> = (0x8000_0002u32..=0x8000_0004).flat_map(|l| bytes(&regs(l))).collect();
        String::from_utf8_lossy(&b).trim_matches(char::from(0)).trim().to_string()
    } else {
        String::new()
    };
    format!("{vendor} {brand}").trim().to_string()
}

#[cfg(not(target_arch = "x86_64"))]
fn cpu_identity() -> String {
    std::env::consts::ARCH.to_string()
}

fn features() -> Vec<String> {
    let mut out = Vec::new();
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::is_x86_feature_detected as has;
        for (name, on) in [("sse4.2", has!("sse4.2")), ("avx", has!("avx")), ("avx2", has!("avx2")), ("fma", has!("fma")), ("avx512f", has!("avx512f"))] {
            if on {
                out.push(name.to_string());
            }
        }
    }
    out
}

/// The buffers the child needs between `fork` and `exec`, made before the fork.
struct Prepared {
    tree: std::ffi::CString,
    target: std::ffi::CString,
    root: std::ffi::CString,
    uid_map: Vec<u8>,
    gid_map: Vec<u8>,
    cpu: Option<libc::cpu_set_t>,
}

/// The CPUs this process may run on (`sched_getaffinity`).
fn allowed_cpus() -> Vec<usize> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set, and the kernel writes at most its size.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    let ok = unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) } == 0;
    if !ok {
        return Vec::new();
    }
    (0..libc::CPU_SETSIZE as usize).filter(|&c| unsafe { libc::CPU_ISSET(c, &set) }).collect()
}

fn os_err(what: &'static str) -> std::io::Error {
    let e = std::io::Error::last_os_error();
    std::io::Error::new(e.kind(), format!("{what}: {e}"))
}

/// Write `data` to `path` with raw calls (async-signal-safe: for the child before `exec`).
fn write_raw(path: &[u8], data: &[u8]) -> bool {
    // SAFETY: `path` is NUL-terminated (the callers' literals), `data` a valid buffer.
    unsafe {
        let fd = libc::open(path.as_ptr().cast(), libc::O_WRONLY | libc::O_CLOEXEC);
        if fd < 0 {
            return false;
        }
        let n = libc::write(fd, data.as_ptr().cast(), data.len());
        libc::close(fd);
        n == data.len() as isize
    }
}

/// The child side: a mount namespace (a user namespace too where plain `unshare` is refused),
/// private propagation, the tree over [`SYSFS_CPU`], [`FIXED_CPUS`] CPUs.
fn enter(p: &Prepared) -> std::io::Result<()> {
    // SAFETY: raw system calls on buffers that outlive the call; nothing allocates or locks.
    unsafe {
        if libc::unshare(libc::CLONE_NEWNS) != 0 {
            if libc::unshare(libc::CLONE_NEWUSER | libc::CLONE_NEWNS) != 0 {
                return Err(os_err("unshare(CLONE_NEWNS), then with CLONE_NEWUSER"));
            }
            // setgroups must be denied before an unprivileged gid_map is accepted.
            let _ = write_raw(b"/proc/self/setgroups\0", b"deny");
            if !write_raw(b"/proc/self/uid_map\0", &p.uid_map) || !write_raw(b"/proc/self/gid_map\0", &p.gid_map) {
                return Err(os_err("writing the user namespace's uid/gid map"));
            }
        }
        if libc::mount(std::ptr::null(), p.root.as_ptr(), std::ptr::null(), libc::MS_REC | libc::MS_PRIVATE, std::ptr::null()) != 0 {
            return Err(os_err("making / private in the new mount namespace"));
        }
        if libc::mount(p.tree.as_ptr(), p.target.as_ptr(), std::ptr::null(), libc::MS_BIND, std::ptr::null()) != 0 {
            return Err(os_err("bind-mounting the presented CPU tree over /sys/devices/system/cpu"));
        }
        if let Some(set) = &p.cpu {
            if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), set) != 0 {
                return Err(os_err("sched_setaffinity to the presented CPUs"));
            }
        }
    }
    Ok(())
}

/// Make `cmd` run under `mode`: with [`Presentation::Fixed`], in its own mount namespace with
/// `tree` (from [`write_sysfs_tree`]) over [`SYSFS_CPU`] and pinned to [`FIXED_CPUS`] of the CPUs
/// this process may use, the `slot`-th group of them (modulo their number), so that parallel
/// counting jobs use different cores where there are enough.
/// With [`Presentation::Host`], unchanged.
pub fn apply(cmd: &mut Command, mode: Presentation, tree: &Path, slot: usize) -> Result<(), BenchError> {
    if mode == Presentation::Host {
        return Ok(());
    }
    use std::os::unix::ffi::OsStrExt;
    use std::os::unix::process::CommandExt;
    let cstr = |b: &[u8]| std::ffi::CString::new(b).map_err(|_| BenchError::Config { what: format!("{}: a path with a NUL byte", tree.display()) });
    let cpus = allowed_cpus();
    let cpu = (!cpus.is_empty()).then(|| {
        // SAFETY: a zeroed cpu_set_t is a valid empty set; every CPU taken is below CPU_SETSIZE.
        let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
        for i in 0..FIXED_CPUS.min(cpus.len()) {
            unsafe { libc::CPU_SET(cpus[(slot * FIXED_CPUS + i) % cpus.len()], &mut set) };
        }
        set
    });
    // SAFETY: getuid/getgid cannot fail.
    let (uid, gid) = unsafe { (libc::getuid(), libc::getgid()) };
    let p = Prepared { tree: cstr(tree.as_os_str().as_bytes())?, target: cstr(SYSFS_CPU.as_bytes())?, root: cstr(b"/")?, uid_map: format!("{uid} {uid} 1").into_bytes(), gid_map: format!("{gid} {gid} 1").into_bytes(), cpu };
    // SAFETY: `enter` makes only async-signal-safe system calls on `p`, prepared above.
    unsafe {
        cmd.pre_exec(move || enter(&p));
    }
    Ok(())
}

/// The error of a child that could not be started under the fixed presentation.
pub fn explain(mode: Presentation, e: &std::io::Error) -> String {
    match mode {
        Presentation::Fixed => format!(
            "the counted suite shows every workload two CPUs with a fixed cache hierarchy, through a mount namespace, and could not make one ({e}). \
             Run it as root, or where unprivileged user namespaces are allowed (sysctl kernel.unprivileged_userns_clone=1, \
             or AppArmor's kernel.apparmor_restrict_unprivileged_userns=0), or count with --present host: such counts carry this host's \
             signature and are compared only with records of the same signature"
        ),
        Presentation::Host => format!("could not start the counted child: {e}"),
    }
}

/// Run `exe bench count --probe` under valgrind in `mode` (with `tree`, from
/// [`write_sysfs_tree`], in fixed mode) and return what it saw.
pub fn probe(exe: &Path, mode: Presentation, tree: &Path) -> Result<Presented, BenchError> {
    let mut cmd = Command::new("valgrind");
    cmd.args(["--tool=none", "-q"]).arg(exe).args(["bench", "count", "--probe", &mode.to_string()]);
    apply(&mut cmd, mode, tree, 0)?;
    let o = cmd.output().map_err(|e| BenchError::Config { what: explain(mode, &e) })?;
    if !o.status.success() {
        return Err(BenchError::Config { what: format!("the presentation probe under valgrind exited with {}: {}", o.status, String::from_utf8_lossy(&o.stderr).trim()) });
    }
    let text = String::from_utf8_lossy(&o.stdout);
    let line = text.lines().rev().find(|l| l.trim_start().starts_with('{')).unwrap_or("");
    serde_json::from_str(line).map_err(|e| BenchError::Format { path: "bench count --probe".into(), what: format!("not a presentation report ({e}): {text}") })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tree_reads_back_as_the_caches_written() {
        let d = std::env::temp_dir().join(format!("qcreep-present-{}", std::process::id()));
        write_sysfs_tree(&d, &FIXED_CACHES, 2).unwrap();
        let read = |p: &str| std::fs::read_to_string(d.join(p)).unwrap().trim().to_string();
        assert_eq!(read("online"), "0-1");
        assert_eq!(read("cpu1/cache/index2/shared_cpu_list"), "1");
        assert_eq!(read("cpu1/cache/index3/shared_cpu_list"), "0-1");
        assert_eq!(read("cpu0/cache/index0/type"), "Data");
        assert_eq!(read("cpu0/cache/index0/size"), "32K");
        assert_eq!(read("cpu0/cache/index1/type"), "Instruction");
        assert_eq!(read("cpu0/cache/index2/size"), "512K");
        assert_eq!(read("cpu0/cache/index3/size"), "16M");
        assert_eq!(read("cpu0/cache/index3/number_of_sets"), (16 * 1024 * 1024 / (16 * 64)).to_string());
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_signature_names_what_differs() {
        let p = Presented { mode: Presentation::Fixed, cpu: "GenuineIntel X".into(), features: vec!["avx2".into()], cpus: 2, gemm_019: FIXED_CACHES.to_vec(), gemm_018: FIXED_CACHES.to_vec() };
        assert_eq!(p.signature(), "GenuineIntel X [avx2], 2 CPUs, caches L1 32K 8-way, L2 512K 8-way, L3 16M 16-way (64 B lines)");
        let mut q = p.clone();
        q.mode = Presentation::Host;
        assert_eq!(p.signature(), q.signature(), "the mode is how, not what: equal hierarchies compare");
        q.gemm_018[1].bytes = 1 << 20;
        assert!(q.signature().contains("faer's gemm") && q.signature() != p.signature());
        assert!("fixed".parse::<Presentation>().is_ok() && "cached".parse::<Presentation>().is_err());
    }
}
