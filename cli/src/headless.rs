//! A headless machine's runtime folder for the Vulkan stack, so that probing wgpu prints nothing.
//!
//! # Why
//! Creating a wgpu device loads the Vulkan ICDs, and Mesa's Wayland WSI asks libwayland for a
//! display, which prints `error: XDG_RUNTIME_DIR is invalid or not set in the environment.` once
//! per probe when the variable is missing (four lines before a passing `qcreep conform` on a CI
//! machine or over ssh). No display is wanted: with the variable naming an empty private folder
//! the connection fails quietly and wgpu goes on headless. Reproduce with `env -u XDG_RUNTIME_DIR
//! qcreep conform --device wgpu --dtype f32` before and after.
//!
//! # What
//! Where `XDG_RUNTIME_DIR` is unset or not a folder, it is set to `$TMPDIR/qcreep-runtime-UID`
//! (created with mode 0700 if missing; a path that exists but is not a folder of this user with
//! that mode is left alone, and so is the variable). A folder the user named is never changed.
#![allow(unsafe_code)]

/// Set `XDG_RUNTIME_DIR` to a private empty folder where it is missing (see the module docs).
/// Called first thing in `main`, before any thread exists.
pub fn runtime_dir() {
    if std::env::var_os("XDG_RUNTIME_DIR").is_some_and(|d| std::path::Path::new(&d).is_dir()) {
        return;
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
        // SAFETY: getuid cannot fail.
        let uid = unsafe { libc::getuid() };
        let dir = std::env::temp_dir().join(format!("qcreep-runtime-{uid}"));
        let _ = std::fs::DirBuilder::new().mode(0o700).create(&dir);
        let ours = std::fs::symlink_metadata(&dir).is_ok_and(|m| m.is_dir() && m.uid() == uid && m.permissions().mode() & 0o777 == 0o700);
        if ours {
            // SAFETY: no other thread exists yet (the first call in `main`), so nothing reads the
            // environment concurrently.
            unsafe { std::env::set_var("XDG_RUNTIME_DIR", &dir) };
        }
    }
}
