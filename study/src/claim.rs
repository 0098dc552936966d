//! Claims on study cells: one process runs a cell at a time.
//!
//! `submit.sh` resubmits every cell without a finished record, so a cell still running on a slow
//! node would be started a second time into the same work folder. Before a process trains a cell
//! it claims it: `DIR/claims/NNNN.json` (`qcreep.study-claim/1`) records who holds it. The claim is
//! made atomically by hard-linking a fully written temporary file to that name (`link` fails when
//! the name exists, on local file systems and on NFS alike), so of two processes that race for a
//! cell exactly one gets it. The holder refreshes the file's modification time (its heartbeat)
//! while it trains, and removes the claim when it is done, finished or failed.
//!
//! # `qcreep.study-claim/1`
//! `{ "schema", "cell": id, "host", "pid", "pid_start": clock ticks since boot (from
//! /proc/PID/stat, so a reused pid is not mistaken for the holder), "job": "JOBID" or
//! "ARRAYJOB_TASK" (Slurm) or null, "claimed_at": Unix seconds }`.
//!
//! # When a claim is stale
//! - On the same host: when no process with that pid and start time exists (it exited or was
//!   killed, whatever its heartbeat says). A live holder is never stale here, however slow.
//! - On another host: when its heartbeat is older than the stale limit (`--stale-after`,
//!   [`STALE_AFTER_S`] by default; the holder beats at least every [`BEAT_S`] seconds while it
//!   trains, far more often than a slow node needs).
//!
//! A stale claim is taken over: it is renamed aside (only one process can rename a given file),
//! checked to be the one read, and replaced by a fresh claim.
use crate::StudyError;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// Schema of a claim file.
pub const CLAIM_SCHEMA: &str = "qcreep.study-claim/1";

/// Default stale limit for a claim from another host, in seconds.
pub const STALE_AFTER_S: u64 = 600;

/// The holder refreshes its heartbeat at most this often, in seconds.
pub const BEAT_S: u64 = 30;

/// Who holds a cell.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Holder {
    /// [`CLAIM_SCHEMA`].
    pub schema: String,
    /// The cell's identity.
    pub cell: String,
    /// Host name.
    pub host: String,
    /// Process id.
    pub pid: u32,
    /// The process's start time in clock ticks since boot (`None` where /proc is missing).
    pub pid_start: Option<u64>,
    /// Slurm job (`JOBID`, or `ARRAYJOB_TASK` for an array task), if any.
    pub job: Option<String>,
    /// Unix seconds.
    pub claimed_at: u64,
}

impl Holder {
    /// This process, for `cell`.
    pub fn me(cell: &str) -> Self {
        let job = match (std::env::var("SLURM_ARRAY_JOB_ID"), std::env::var("SLURM_ARRAY_TASK_ID"), std::env::var("SLURM_JOB_ID")) {
            (Ok(a), Ok(t), _) => Some(format!("{a}_{t}")),
            (_, _, Ok(j)) => Some(j),
            _ => None,
        };
        let pid = std::process::id();
        Self { schema: CLAIM_SCHEMA.into(), cell: cell.into(), host: hostname(), pid, pid_start: pid_start(pid), job, claimed_at: now_s() }
    }

    /// `process P on host H (Slurm job J)`.
    pub fn describe(&self) -> String {
        format!("process {} on host {}{}", self.pid, self.host, self.job.as_ref().map(|j| format!(" (Slurm job {j})")).unwrap_or_default())
    }
}

/// What [`claim`] found.
#[derive(Debug)]
pub enum Claimed {
    /// This process holds the cell now.
    Mine(Claim),
    /// Another process does, alive as far as can be told.
    Held {
        /// The holder.
        holder: Holder,
        /// Seconds since its last heartbeat.
        beat_age_s: u64,
    },
}

/// A held claim; dropping it removes the claim file.
#[derive(Debug)]
pub struct Claim {
    path: PathBuf,
    last_beat: std::time::Instant,
    /// The stale claim this one replaced, if any.
    pub took_over: Option<Holder>,
}

impl Claim {
    /// Refresh the heartbeat if [`BEAT_S`] have passed since the last one.
    pub fn beat(&mut self) {
        if self.last_beat.elapsed() >= Duration::from_secs(BEAT_S) {
            self.beat_now();
        }
    }

    /// Refresh the heartbeat now (best effort: a failed refresh only ages the claim).
    pub fn beat_now(&mut self) {
        if let Ok(f) = std::fs::File::options().append(true).open(&self.path) {
            let _ = f.set_modified(SystemTime::now());
        }
        self.last_beat = std::time::Instant::now();
    }
}

impl Drop for Claim {
    /// Release the claim, if it is still this process's (another may have taken it over as
    /// stale, say after this process was stopped for longer than the stale limit).
    fn drop(&mut self) {
        let mine = std::fs::read_to_string(&self.path).ok().and_then(|t| serde_json::from_str::<Holder>(&t).ok()).is_some_and(|h| h.pid == std::process::id() && h.host == hostname());
        if mine {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

/// The claim file of cell `index` under study folder `root`.
pub fn path(root: &Path, index: usize) -> PathBuf {
    root.join("claims").join(format!("{index:04}.json"))
}

/// Claim cell `index` (identity `id`) of the study in `root`; `stale_after` is the limit for
/// claims from other hosts (module docs).
pub fn claim(root: &Path, index: usize, id: &str, stale_after: Duration) -> Result<Claimed, StudyError> {
    let io = |p: &Path, e| StudyError::Io { path: p.display().to_string(), source: e };
    let p = path(root, index);
    let dir = p.parent().expect("claims folder");
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    let me = Holder::me(id);
    let tmp = dir.join(format!(".{index:04}.{}.{}.tmp", me.host, me.pid));
    let text = serde_json::to_string_pretty(&me).expect("a claim serialises");
    std::fs::write(&tmp, text.as_bytes()).map_err(|e| io(&tmp, e))?;
    let mut took_over = None;
    let out = loop {
        match std::fs::hard_link(&tmp, &p) {
            Ok(()) => break Claimed::Mine(Claim { path: p.clone(), last_beat: std::time::Instant::now(), took_over }),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
            Err(e) => {
                let _ = std::fs::remove_file(&tmp);
                return Err(io(&p, e));
            }
        }
        // Someone holds it: read who, and whether the claim is stale.
        let (holder_text, age) = match (std::fs::read_to_string(&p), std::fs::metadata(&p).and_then(|m| m.modified())) {
            (Ok(t), Ok(m)) => (t, SystemTime::now().duration_since(m).unwrap_or_default()),
            // Released between our link and our read: try again.
            _ => continue,
        };
        let holder: Option<Holder> = serde_json::from_str(&holder_text).ok();
        let stale = match &holder {
            Some(h) => is_stale(h, age, stale_after),
            // Unreadable (a truncated file from a full disk): stale once old.
            None => age > stale_after,
        };
        if !stale {
            let _ = std::fs::remove_file(&tmp);
            let holder = holder.unwrap_or_else(|| Holder { schema: CLAIM_SCHEMA.into(), cell: id.into(), host: "?".into(), pid: 0, pid_start: None, job: None, claimed_at: 0 });
            return Ok(Claimed::Held { holder, beat_age_s: age.as_secs() });
        }
        // Take the stale claim over: rename it aside; only one process can rename this file.
        let aside = dir.join(format!(".{index:04}.stale.{}.{}", me.host, me.pid));
        if std::fs::rename(&p, &aside).is_err() {
            continue;
        }
        if std::fs::read_to_string(&aside).ok().as_deref() != Some(holder_text.as_str()) {
            // Between our read and our rename the stale claim was replaced by a fresh one: put
            // that one back (if nobody took the name meanwhile) and look again.
            let _ = std::fs::hard_link(&aside, &p);
            let _ = std::fs::remove_file(&aside);
            continue;
        }
        let _ = std::fs::remove_file(&aside);
        took_over = holder;
    };
    let _ = std::fs::remove_file(&tmp);
    Ok(out)
}

/// Whether `h`, last heard of `age` ago, is stale (module docs).
pub fn is_stale(h: &Holder, age: Duration, stale_after: Duration) -> bool {
    if h.host == hostname() {
        return !alive(h.pid, h.pid_start);
    }
    age > stale_after
}

/// Whether process `pid` (with start time `start`, when known) exists on this host.
fn alive(pid: u32, start: Option<u64>) -> bool {
    if !Path::new("/proc/self/stat").exists() {
        // No /proc: trust the claim (the heartbeat limit does not apply to this host).
        return true;
    }
    match (pid_start(pid), start) {
        (None, _) => false,
        (Some(now), Some(then)) => now == then,
        (Some(_), None) => true,
    }
}

/// Start time of `pid` in clock ticks since boot (field 22 of /proc/PID/stat).
fn pid_start(pid: u32) -> Option<u64> {
    proc_stat_field(&pid.to_string(), 22)
}

/// Field `n` (1-based, as `proc(5)` numbers them, from 3 on) of `/proc/PID/stat`, `PID` a number
/// or `self`; `None` without it.
pub fn proc_stat_field(pid: &str, n: usize) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name (field 2) is in parentheses and may hold spaces: split after the last ')'.
    let rest = &s[s.rfind(')')? + 1..];
    rest.split_whitespace().nth(n.checked_sub(3)?)?.parse().ok()
}

/// This machine's host name.
pub fn hostname() -> String {
    for p in ["/proc/sys/kernel/hostname", "/etc/hostname"] {
        if let Ok(s) = std::fs::read_to_string(p) {
            let s = s.trim();
            if !s.is_empty() {
                return s.to_string();
            }
        }
    }
    std::env::var("HOSTNAME").unwrap_or_else(|_| "unknown".into())
}

fn now_s() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmpdir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("qcreep-claim-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn one_holder_then_released() {
        let d = tmpdir("one");
        let Claimed::Mine(c) = claim(&d, 3, "x/level0/torch/seed1", Duration::from_secs(600)).unwrap() else { panic!("first claim refused") };
        // A second claim from this very process: the holder is alive, so it is refused.
        match claim(&d, 3, "x/level0/torch/seed1", Duration::from_secs(600)).unwrap() {
            Claimed::Held { holder, .. } => assert_eq!(holder.pid, std::process::id()),
            Claimed::Mine(_) => panic!("a held cell was claimed twice"),
        }
        drop(c);
        assert!(!path(&d, 3).exists(), "dropping the claim removes its file");
        // A claim taken over by another process is not removed by the old holder's release.
        let Claimed::Mine(c) = claim(&d, 3, "x", Duration::from_secs(600)).unwrap() else { panic!("claim refused") };
        let mut other = Holder::me("x");
        other.pid = 1;
        std::fs::write(path(&d, 3), serde_json::to_string(&other).unwrap()).unwrap();
        drop(c);
        assert!(path(&d, 3).exists(), "the other process's claim stays");
        std::fs::remove_file(path(&d, 3)).unwrap();
        assert!(matches!(claim(&d, 3, "x", Duration::from_secs(600)).unwrap(), Claimed::Mine(_)));
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn dead_local_holder_is_stale_and_taken_over() {
        let d = tmpdir("dead");
        std::fs::create_dir_all(d.join("claims")).unwrap();
        // A claim of a process that has exited: a child we waited for.
        let child = std::process::Command::new("true").spawn().unwrap();
        let pid = child.id();
        let _ = child.wait_with_output();
        let mut h = Holder::me("c");
        h.pid = pid;
        h.pid_start = Some(1);
        std::fs::write(path(&d, 0), serde_json::to_string(&h).unwrap()).unwrap();
        match claim(&d, 0, "c", Duration::from_secs(600)).unwrap() {
            Claimed::Mine(c) => assert_eq!(c.took_over.as_ref().map(|h| h.pid), Some(pid)),
            Claimed::Held { .. } => panic!("the claim of an exited process was not taken over"),
        }
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn remote_holder_stale_only_after_the_limit() {
        let mut h = Holder::me("c");
        h.host = format!("{}-elsewhere", hostname());
        assert!(!is_stale(&h, Duration::from_secs(599), Duration::from_secs(600)));
        assert!(is_stale(&h, Duration::from_secs(601), Duration::from_secs(600)));
        // The same host: only liveness counts, whatever the heartbeat's age.
        let me = Holder::me("c");
        assert!(!is_stale(&me, Duration::from_secs(86_400), Duration::from_secs(600)));
    }
}
