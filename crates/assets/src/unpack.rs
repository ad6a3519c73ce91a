//! Selective, limited unpacking of tar.gz (sdist) and zip (wheel) archives.
//!
//! Only entries that the package's [`Package::map_entry`] selects are written; every
//! selected entry must have a relative path of normal components (no `..`, no
//! absolute paths) and at most [`MAX_ENTRY_BYTES`] unpacked (DESIGN §10). Only regular
//! files are written (links and special files are ignored).

use std::io::{Read, Write};
use std::path::{Component, Path, PathBuf};

use crate::error::{AssetError, Result};
use crate::{ArchiveKind, Package};

/// Largest unpacked archive entry we accept (DESIGN §10).
pub const MAX_ENTRY_BYTES: u64 = 512 * 1024 * 1024;

/// Checks that `rel` is a relative path of normal components only.
fn safe_relative(archive: &Path, rel: &str) -> Result<PathBuf> {
    let p = Path::new(rel);
    if rel.is_empty() || rel.contains('\\') {
        return Err(AssetError::archive(archive, format!("unsafe entry path {rel:?}")));
    }
    for c in p.components() {
        match c {
            Component::Normal(_) => {}
            _ => return Err(AssetError::archive(archive, format!("unsafe entry path {rel:?} (absolute or `..`)"))),
        }
    }
    Ok(p.to_path_buf())
}

/// Copies at most `declared` ≤ limit bytes of `reader` to `out/rel`.
fn write_entry(archive: &Path, out: &Path, rel: &str, declared: u64, reader: &mut dyn Read) -> Result<()> {
    if declared > MAX_ENTRY_BYTES {
        return Err(AssetError::Limit {
            path: archive.to_path_buf(),
            what: format!("entry {rel} unpacked size"),
            value: declared,
            limit: MAX_ENTRY_BYTES,
        });
    }
    let dest = out.join(safe_relative(archive, rel)?);
    if let Some(parent) = dest.parent() {
        std::fs::create_dir_all(parent).map_err(|e| AssetError::io(parent, e))?;
    }
    let file = std::fs::File::create(&dest).map_err(|e| AssetError::io(&dest, e))?;
    let mut w = std::io::BufWriter::new(file);
    // Never trust the declared size alone: read one byte past the limit to detect lies.
    let mut limited = reader.take(MAX_ENTRY_BYTES + 1);
    let n =
        std::io::copy(&mut limited, &mut w).map_err(|e| AssetError::archive(archive, format!("entry {rel}: {e}")))?;
    if n > MAX_ENTRY_BYTES {
        return Err(AssetError::Limit {
            path: archive.to_path_buf(),
            what: format!("entry {rel} unpacked size"),
            value: n,
            limit: MAX_ENTRY_BYTES,
        });
    }
    w.flush().map_err(|e| AssetError::io(&dest, e))?;
    Ok(())
}

/// Unpacks the entries `pkg` selects from `archive` into `out`, returning the written
/// paths relative to `out` (sorted, `/`-separated).
pub(crate) fn unpack(pkg: &Package, archive: &Path, out: &Path) -> Result<Vec<String>> {
    let mut files = match pkg.kind {
        ArchiveKind::TarGz => unpack_tar_gz(pkg, archive, out)?,
        ArchiveKind::Zip => unpack_zip(pkg, archive, out)?,
    };
    files.sort();
    files.dedup();
    for req in pkg.required {
        if files.binary_search(&req.to_string()).is_err() {
            return Err(AssetError::archive(archive, format!("expected entry for {req} is missing")));
        }
    }
    Ok(files)
}

fn unpack_tar_gz(pkg: &Package, archive: &Path, out: &Path) -> Result<Vec<String>> {
    let file = std::fs::File::open(archive).map_err(|e| AssetError::io(archive, e))?;
    let gz = flate2::read::GzDecoder::new(std::io::BufReader::new(file));
    let mut tar = tar::Archive::new(gz);
    let mut files = Vec::new();
    let entries = tar.entries().map_err(|e| AssetError::archive(archive, e))?;
    for entry in entries {
        let mut entry = entry.map_err(|e| AssetError::archive(archive, e))?;
        if !entry.header().entry_type().is_file() {
            continue;
        }
        let name = {
            let bytes = entry.path_bytes();
            String::from_utf8_lossy(&bytes).into_owned()
        };
        let Some(rel) = pkg.map_entry(&name) else { continue };
        let size = entry.header().size().map_err(|e| AssetError::archive(archive, e))?;
        write_entry(archive, out, &rel, size, &mut entry)?;
        files.push(rel);
    }
    Ok(files)
}

fn unpack_zip(pkg: &Package, archive: &Path, out: &Path) -> Result<Vec<String>> {
    let file = std::fs::File::open(archive).map_err(|e| AssetError::io(archive, e))?;
    let mut zip = zip::ZipArchive::new(std::io::BufReader::new(file)).map_err(|e| AssetError::archive(archive, e))?;
    let mut files = Vec::new();
    for i in 0..zip.len() {
        let mut entry = zip.by_index(i).map_err(|e| AssetError::archive(archive, e))?;
        if !entry.is_file() {
            continue;
        }
        let name = entry.name().to_string();
        let Some(rel) = pkg.map_entry(&name) else { continue };
        let size = entry.size();
        write_entry(archive, out, &rel, size, &mut entry)?;
        files.push(rel);
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_unsafe_paths() {
        let a = Path::new("x.zip");
        assert!(safe_relative(a, "dlib/a.dat").is_ok());
        assert!(safe_relative(a, "dlib/../../etc/passwd").is_err());
        assert!(safe_relative(a, "/etc/passwd").is_err());
        assert!(safe_relative(a, "./a").is_err());
        assert!(safe_relative(a, "").is_err());
        assert!(safe_relative(a, "a\\..\\b").is_err());
    }
}
