//! Output paths: the one rule every command that writes OUT follows (DESIGN §7, §10).
//!
//! * [`check_output`]: OUT may be written when it does not exist or is an empty
//!   folder; anything else (a file, a folder with entries) only with `--force`.
//!   Otherwise [`PipelineError::OutputExists`], which the CLI reports with exit code 2
//!   and the advice to pass `--force`.
//! * [`OutputDir`]: a result folder is written under a temporary sibling name
//!   (`.OUT.tmp-PID`) and renamed into place only when complete, so OUT never holds a
//!   half-written result; on failure (or drop) the temporary folder is removed and an
//!   existing OUT is left as it was.

use std::path::{Path, PathBuf};

use crate::{PipelineError, Result};

/// Whether `out` holds something that `--force` would replace: a file, or a folder
/// with entries. A missing path and an empty folder hold nothing.
fn holds_something(out: &Path) -> Result<bool> {
    match std::fs::symlink_metadata(out) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(false),
        Err(e) => Err(PipelineError::io("output", out, e)),
        Ok(m) if m.is_dir() => {
            let mut entries = std::fs::read_dir(out).map_err(|e| PipelineError::io("output", out, e))?;
            Ok(entries.next().is_some())
        }
        Ok(_) => Ok(true),
    }
}

/// The output rule (module doc): `Ok` when `out` may be written.
pub fn check_output(out: &Path, force: bool) -> Result<()> {
    if !force && holds_something(out)? {
        return Err(PipelineError::OutputExists { path: out.to_path_buf() });
    }
    Ok(())
}

/// A result folder being written under a temporary name (module doc).
#[derive(Debug)]
pub struct OutputDir {
    out: PathBuf,
    tmp: PathBuf,
    force: bool,
    committed: bool,
}

impl OutputDir {
    /// Checks `out` ([`check_output`]) and creates the empty temporary folder beside it.
    pub fn begin(out: &Path, force: bool) -> Result<Self> {
        check_output(out, force)?;
        let tmp = hifihead_core::io::temp_sibling(out);
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(|e| PipelineError::io("output", &tmp, e))?;
        }
        std::fs::create_dir_all(&tmp).map_err(|e| PipelineError::io("output", &tmp, e))?;
        Ok(OutputDir { out: out.to_path_buf(), tmp, force, committed: false })
    }

    /// Where to write: the temporary folder.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// The final folder.
    pub fn out(&self) -> &Path {
        &self.out
    }

    /// Replaces `out` by the temporary folder. The rule is checked again (something
    /// may have appeared at `out` meanwhile).
    pub fn commit(mut self) -> Result<PathBuf> {
        check_output(&self.out, self.force)?;
        match std::fs::symlink_metadata(&self.out) {
            Ok(m) if m.is_dir() => {
                std::fs::remove_dir_all(&self.out).map_err(|e| PipelineError::io("output", &self.out, e))?
            }
            Ok(_) => std::fs::remove_file(&self.out).map_err(|e| PipelineError::io("output", &self.out, e))?,
            Err(_) => {}
        }
        std::fs::rename(&self.tmp, &self.out).map_err(|e| PipelineError::io("output", &self.out, e))?;
        self.committed = true;
        Ok(self.out.clone())
    }
}

impl Drop for OutputDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_rule() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("missing");
        let empty = dir.path().join("empty");
        std::fs::create_dir(&empty).unwrap();
        let full = dir.path().join("full");
        std::fs::create_dir(&full).unwrap();
        std::fs::write(full.join("x"), b"x").unwrap();
        let file = dir.path().join("file.obj");
        std::fs::write(&file, b"").unwrap();
        for p in [&missing, &empty] {
            check_output(p, false).unwrap();
        }
        for p in [&full, &file] {
            let e = check_output(p, false).unwrap_err();
            assert!(e.is_usage(), "{e}");
            let msg = e.to_string();
            assert!(msg.contains("--force") && msg.contains(&p.display().to_string()), "{msg}");
            check_output(p, true).unwrap();
        }
    }

    #[test]
    fn commit_replaces_and_drop_cleans_up() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        // A failed job leaves nothing behind.
        let o = OutputDir::begin(&out, false).unwrap();
        std::fs::write(o.path().join("a"), b"1").unwrap();
        drop(o);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        // A completed job appears under its name only.
        let o = OutputDir::begin(&out, false).unwrap();
        std::fs::write(o.path().join("a"), b"1").unwrap();
        assert!(!out.exists());
        o.commit().unwrap();
        assert_eq!(std::fs::read(out.join("a")).unwrap(), b"1");
        // Now OUT holds something: refused without --force, replaced with it.
        assert!(OutputDir::begin(&out, false).unwrap_err().is_usage());
        let o = OutputDir::begin(&out, true).unwrap();
        std::fs::write(o.path().join("b"), b"2").unwrap();
        o.commit().unwrap();
        assert!(!out.join("a").exists() && out.join("b").is_file());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "no temporary folder left");
    }
}
