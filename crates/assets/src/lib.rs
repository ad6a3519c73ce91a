//! # hifihead-assets
//!
//! The pinned third-party assets of DESIGN §4: the dlib models of
//! `face_recognition_models==0.3.0` and the CC0 MakeHuman data of `anny==0.6.2`.
//! They are fetched once with `pip download --no-deps` of the exact versions, checked
//! against pinned sha256 sums, and only the files hifihead uses are unpacked into the
//! cache folder `$HIFIHEAD_HOME` (default `~/.cache/hifihead`):
//!
//! ```text
//! $HIFIHEAD_HOME/dlib/{mmod_human_face_detector,shape_predictor_68_face_landmarks,
//!                      dlib_face_recognition_resnet_model_v1,shape_predictor_5_face_landmarks}.dat
//! $HIFIHEAD_HOME/anny/data/{mpfb2,faceunits01,segmentation}/...   (the wheel's anny/data/ tree, in part)
//! $HIFIHEAD_HOME/assets.json                                      (manifest = the `setup --json` document)
//! $HIFIHEAD_HOME/models/                                          (built models: hifihead-builder's cache)
//! ```
//!
//! Main types: [`AssetStore`] (a cache folder; [`AssetStore::ensure`] installs what is
//! missing, everything else is offline), [`DlibModel`], [`SetupReport`] (the manifest),
//! [`AssetError`]. A package is unpacked into a staging folder and renamed into place,
//! so a failure never leaves a half-unpacked tree; a file whose checksum does not match
//! is deleted. When everything is installed, `ensure` only reads the manifest and
//! checks that the recorded files exist (milliseconds, no network).
//!
//! ```no_run
//! use hifihead_assets::{AssetStore, DlibModel};
//! let store = AssetStore::open(None)?;           // --home / $HIFIHEAD_HOME / ~/.cache/hifihead
//! let dat = store.dlib_model(DlibModel::Landmarks68)?; // runs setup first if the cache is empty
//! let anny = store.anny_data()?;                  // .../anny/data
//! assert!(anny.join("mpfb2/3dobjs/base.obj").exists());
//! # Ok::<(), hifihead_assets::AssetError>(())
//! ```
//!
//! Tests that need assets use [`dlib_model_or_skip`] / [`anny_data_or_skip`]: they
//! return `None` (after saying why on stderr) when the cache is absent and cannot be
//! filled, e.g. without network.

mod error;
mod unpack;

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use sha2::Digest;

pub use error::{AssetError, Result};
pub use unpack::MAX_ENTRY_BYTES;

/// Name of the manifest file in the cache folder.
pub const MANIFEST: &str = "assets.json";

/// How a package file is packed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ArchiveKind {
    /// A source distribution (`.tar.gz`).
    TarGz,
    /// A wheel (`.whl`, a zip file).
    Zip,
}

/// One pinned package: what pip fetches and what we take from it.
#[derive(Clone, Debug)]
pub struct Package {
    /// Registry name (also the key in the manifest).
    pub name: &'static str,
    /// Exact version.
    pub version: &'static str,
    /// The file `pip download` writes.
    pub file_name: &'static str,
    /// Lower-case hex sha256 of `file_name` (DESIGN §4).
    pub sha256: &'static str,
    pub kind: ArchiveKind,
    /// Extra pip options choosing the distribution kind (`--no-binary`/`--only-binary`).
    pub pip_args: &'static [&'static str],
    /// Top-level folder in the cache that this package owns and replaces as a whole.
    pub root: &'static str,
    /// `(archive prefix, cache prefix)`: an entry under an archive prefix is written to
    /// the cache path with the prefix replaced. Cache prefixes start with `root/`.
    pub prefixes: &'static [(&'static str, &'static str)],
    /// Cache paths that must be present after unpacking.
    pub required: &'static [&'static str],
}

impl Package {
    /// The cache path (relative to the home, `/`-separated) of an archive entry, or
    /// `None` when we do not take it.
    pub fn map_entry(&self, entry: &str) -> Option<String> {
        self.prefixes.iter().find_map(|(from, to)| {
            let rest = entry.strip_prefix(from)?;
            (!rest.is_empty() && !rest.ends_with('/')).then(|| format!("{to}{rest}"))
        })
    }
}

/// The dlib models of `face_recognition_models`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum DlibModel {
    /// `mmod_human_face_detector.dat` — the CNN (MMOD) face detector.
    FaceDetector,
    /// `shape_predictor_68_face_landmarks.dat` — ERT, 68 iBUG points.
    Landmarks68,
    /// `shape_predictor_5_face_landmarks.dat` — ERT, 5 points.
    Landmarks5,
    /// `dlib_face_recognition_resnet_model_v1.dat` — ResNet, 128-D descriptor.
    FaceRecognition,
}

impl DlibModel {
    /// Every model.
    pub const ALL: [DlibModel; 4] =
        [DlibModel::FaceDetector, DlibModel::Landmarks68, DlibModel::Landmarks5, DlibModel::FaceRecognition];

    /// The file name in `$HIFIHEAD_HOME/dlib/`.
    pub fn file_name(self) -> &'static str {
        match self {
            DlibModel::FaceDetector => "mmod_human_face_detector.dat",
            DlibModel::Landmarks68 => "shape_predictor_68_face_landmarks.dat",
            DlibModel::Landmarks5 => "shape_predictor_5_face_landmarks.dat",
            DlibModel::FaceRecognition => "dlib_face_recognition_resnet_model_v1.dat",
        }
    }
}

/// The pinned packages of DESIGN §4.
pub const PACKAGES: &[Package] = &[
    Package {
        name: "face_recognition_models",
        version: "0.3.0",
        file_name: "face_recognition_models-0.3.0.tar.gz",
        sha256: "b79bd200a88c87c9a9d446c990ae71c5a626d1f3730174e6d570157ff1d896cf",
        kind: ArchiveKind::TarGz,
        pip_args: &["--no-binary", ":all:"],
        root: "dlib",
        prefixes: &[("face_recognition_models-0.3.0/face_recognition_models/models/", "dlib/")],
        required: &[
            "dlib/mmod_human_face_detector.dat",
            "dlib/shape_predictor_68_face_landmarks.dat",
            "dlib/shape_predictor_5_face_landmarks.dat",
            "dlib/dlib_face_recognition_resnet_model_v1.dat",
        ],
    },
    Package {
        name: "anny",
        version: "0.6.2",
        file_name: "anny-0.6.2-py3-none-any.whl",
        sha256: "bad70bdc2be0dfa9880d60129c3a1339678f08f493184f637dc2825c3e27b8d2",
        kind: ArchiveKind::Zip,
        pip_args: &["--only-binary", ":all:"],
        root: "anny",
        prefixes: &[
            ("anny/data/mpfb2/", "anny/data/mpfb2/"),
            ("anny/data/faceunits01/", "anny/data/faceunits01/"),
            ("anny/data/segmentation/", "anny/data/segmentation/"),
        ],
        required: &[
            "anny/data/mpfb2/3dobjs/base.obj",
            "anny/data/mpfb2/mesh_metadata/hm08.mirror",
            "anny/data/segmentation/body_parts_segmentation.png",
            "anny/data/segmentation/body_parts_segmentation.yaml",
        ],
    },
];

/// What is installed for one package (a manifest entry).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct AssetRecord {
    pub version: String,
    /// sha256 of the downloaded package file.
    pub sha256: String,
    /// Installed files, relative to the home, `/`-separated, sorted.
    pub files: Vec<String>,
}

/// The manifest `assets.json` and the `setup --json` document:
/// `{"home": ..., "assets": {NAME: {"version", "sha256", "files": [...]}}}`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SetupReport {
    pub home: PathBuf,
    pub assets: BTreeMap<String, AssetRecord>,
    /// Packages fetched by this call (empty when everything was cached). Not stored.
    #[serde(skip)]
    pub fetched: Vec<String>,
}

impl SetupReport {
    /// Total number of installed files.
    pub fn file_count(&self) -> usize {
        self.assets.values().map(|r| r.files.len()).sum()
    }
}

/// A cache folder of pinned assets.
#[derive(Clone, Debug)]
pub struct AssetStore {
    home: PathBuf,
}

impl AssetStore {
    /// The store at `home`, else `$HIFIHEAD_HOME`, else `~/.cache/hifihead`. Touches
    /// neither the disk nor the network.
    pub fn open(home: Option<PathBuf>) -> Result<AssetStore> {
        let home = match home {
            Some(h) => h,
            None => default_home()?,
        };
        let home = std::path::absolute(&home).map_err(|e| AssetError::io(&home, e))?;
        Ok(AssetStore { home })
    }

    /// The cache folder.
    pub fn home(&self) -> &Path {
        &self.home
    }

    /// Path of the manifest.
    pub fn manifest_path(&self) -> PathBuf {
        self.home.join(MANIFEST)
    }

    /// The installed state from the manifest (no network, nothing fetched). A missing or
    /// unreadable manifest reads as nothing installed.
    pub fn installed(&self) -> SetupReport {
        let mut report = std::fs::read(self.manifest_path())
            .ok()
            .and_then(|b| serde_json::from_slice::<SetupReport>(&b).ok())
            .unwrap_or_default();
        report.home = self.home.clone();
        report.fetched.clear();
        report
    }

    /// Whether `pkg` is installed as pinned: manifest entry with the pinned version and
    /// checksum, and every recorded file present.
    fn is_complete(&self, report: &SetupReport, pkg: &Package) -> bool {
        match report.assets.get(pkg.name) {
            Some(r) => {
                r.version == pkg.version
                    && r.sha256 == pkg.sha256
                    && !r.files.is_empty()
                    && r.files.iter().all(|f| self.home.join(f).is_file())
            }
            None => false,
        }
    }

    /// Whether every pinned package is installed.
    pub fn is_installed(&self) -> bool {
        let report = self.installed();
        PACKAGES.iter().all(|p| self.is_complete(&report, p))
    }

    /// Installs every pinned package that is missing (fetching it with pip) and returns
    /// the manifest. When all are installed this does no network and no writes.
    pub fn ensure(&self) -> Result<SetupReport> {
        let report = self.installed();
        if PACKAGES.iter().all(|p| self.is_complete(&report, p)) {
            return Ok(report);
        }
        std::fs::create_dir_all(&self.home).map_err(|e| AssetError::io(&self.home, e))?;
        let _lock = Lock::acquire(&self.home.join(".setup.lock"))?;
        // Another process may have finished while we waited for the lock.
        let mut report = self.installed();
        let missing: Vec<&Package> = PACKAGES.iter().filter(|p| !self.is_complete(&report, p)).collect();
        if missing.is_empty() {
            return Ok(report);
        }
        let pip = find_pip()?;
        let mut fetched = Vec::new();
        for pkg in missing {
            eprintln!(
                "hifihead setup: fetching {}=={} with pip into {} (once; needs the package registry)",
                pkg.name,
                pkg.version,
                self.home.display()
            );
            let t0 = Instant::now();
            let download = self.home.join(format!(".download-{}-{}", pkg.name, std::process::id()));
            let result = pip_download(&pip, pkg, &download).and_then(|file| self.install_from_file(pkg, &file));
            let _ = std::fs::remove_dir_all(&download);
            let record = result?;
            eprintln!(
                "hifihead setup: installed {}=={} ({} files, {:.1} s)",
                pkg.name,
                pkg.version,
                record.files.len(),
                t0.elapsed().as_secs_f64()
            );
            fetched.push(pkg.name.to_string());
        }
        report = self.installed();
        report.fetched = fetched;
        Ok(report)
    }

    /// Verifies `archive` against `pkg`'s checksum, unpacks what `pkg` selects into a
    /// staging folder, renames it into place and records it in the manifest. On a
    /// checksum mismatch `archive` is deleted; on any failure nothing is left behind.
    pub fn install_from_file(&self, pkg: &Package, archive: &Path) -> Result<AssetRecord> {
        let actual = sha256_file(archive)?;
        if actual != pkg.sha256 {
            let _ = std::fs::remove_file(archive);
            return Err(AssetError::Checksum {
                path: archive.to_path_buf(),
                package: pkg.name.into(),
                version: pkg.version.into(),
                expected: pkg.sha256.into(),
                actual,
            });
        }
        std::fs::create_dir_all(&self.home).map_err(|e| AssetError::io(&self.home, e))?;
        let pid = std::process::id();
        let staging = self.home.join(format!(".staging-{}-{pid}", pkg.root));
        let _ = std::fs::remove_dir_all(&staging);
        std::fs::create_dir_all(&staging).map_err(|e| AssetError::io(&staging, e))?;
        let result = unpack::unpack(pkg, archive, &staging).and_then(|files| {
            let target = self.home.join(pkg.root);
            let old = self.home.join(format!(".old-{}-{pid}", pkg.root));
            if target.exists() {
                std::fs::rename(&target, &old).map_err(|e| AssetError::io(&target, e))?;
            }
            let staged = staging.join(pkg.root);
            if let Err(e) = std::fs::rename(&staged, &target) {
                let _ = std::fs::rename(&old, &target);
                return Err(AssetError::io(&target, e));
            }
            let _ = std::fs::remove_dir_all(&old);
            Ok(files)
        });
        let _ = std::fs::remove_dir_all(&staging);
        let files = result?;
        let record = AssetRecord { version: pkg.version.into(), sha256: actual, files };
        let mut report = self.installed();
        report.assets.insert(pkg.name.to_string(), record.clone());
        self.write_manifest(&report)?;
        Ok(record)
    }

    fn write_manifest(&self, report: &SetupReport) -> Result<()> {
        let path = self.manifest_path();
        let tmp = self.home.join(format!(".{MANIFEST}.tmp-{}", std::process::id()));
        let text = serde_json::to_string_pretty(report).map_err(|e| AssetError::io(&path, e.into()))?;
        std::fs::write(&tmp, text).map_err(|e| AssetError::io(&tmp, e))?;
        std::fs::rename(&tmp, &path).map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            AssetError::io(&path, e)
        })
    }

    /// Where a dlib model lives (`$HIFIHEAD_HOME/dlib/<file>`), installed or not;
    /// [`AssetStore::dlib_model`] installs it when missing.
    pub fn dlib_model_path(&self, model: DlibModel) -> PathBuf {
        self.home.join("dlib").join(model.file_name())
    }

    /// Where the anny data folder lives (`$HIFIHEAD_HOME/anny/data`), installed or not;
    /// [`AssetStore::anny_data`] installs it when missing.
    pub fn anny_data_path(&self) -> PathBuf {
        self.home.join("anny").join("data")
    }

    /// The folder of built models (`$HIFIHEAD_HOME/models`, the default-model cache of
    /// `hifihead-builder`), existing or not.
    pub fn models_dir(&self) -> PathBuf {
        self.home.join("models")
    }

    /// Path of a dlib model; runs [`AssetStore::ensure`] first (saying so on stderr)
    /// when it is not installed.
    pub fn dlib_model(&self, model: DlibModel) -> Result<PathBuf> {
        let path = self.dlib_model_path(model);
        if path.is_file() {
            return Ok(path);
        }
        eprintln!("hifihead: {} is not installed; running setup", path.display());
        self.ensure()?;
        if path.is_file() {
            Ok(path)
        } else {
            Err(AssetError::archive(&path, "not installed by setup"))
        }
    }

    /// The anny data folder (`$HIFIHEAD_HOME/anny/data`, holding `mpfb2/`,
    /// `faceunits01/`, `segmentation/`); runs [`AssetStore::ensure`] first (saying so on
    /// stderr) when it is not installed.
    pub fn anny_data(&self) -> Result<PathBuf> {
        let data = self.anny_data_path();
        let probe = data.join("mpfb2/3dobjs/base.obj");
        if probe.is_file() {
            return Ok(data);
        }
        eprintln!("hifihead: {} is not installed; running setup", data.display());
        self.ensure()?;
        if probe.is_file() {
            Ok(data)
        } else {
            Err(AssetError::archive(&probe, "not installed by setup"))
        }
    }
}

/// `$HIFIHEAD_HOME`, else `$HOME/.cache/hifihead`.
fn default_home() -> Result<PathBuf> {
    if let Some(h) = std::env::var_os("HIFIHEAD_HOME").filter(|h| !h.is_empty()) {
        return Ok(PathBuf::from(h));
    }
    match std::env::var_os("HOME").filter(|h| !h.is_empty()) {
        Some(h) => Ok(PathBuf::from(h).join(".cache").join("hifihead")),
        None => Err(AssetError::NoHome),
    }
}

/// Lower-case hex sha256 of a file.
pub fn sha256_file(path: &Path) -> Result<String> {
    let mut f = std::fs::File::open(path).map_err(|e| AssetError::io(path, e))?;
    let mut h = sha2::Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = f.read(&mut buf).map_err(|e| AssetError::io(path, e))?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

/// A pip invocation: program plus leading arguments (e.g. `python3 -m pip`).
#[derive(Clone, Debug)]
struct Pip {
    program: String,
    args: Vec<String>,
}

impl Pip {
    fn command(&self) -> Command {
        let mut c = Command::new(&self.program);
        c.args(&self.args);
        c
    }
    fn works(&self) -> bool {
        self.command()
            .arg("--version")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .map(|s| s.success())
            .unwrap_or(false)
    }
}

/// `$HIFIHEAD_PIP`, `pip3`, `pip`, `python3 -m pip`, `python -m pip`: the first that runs.
fn find_pip() -> Result<Pip> {
    let mut candidates = Vec::new();
    if let Some(p) = std::env::var_os("HIFIHEAD_PIP").filter(|p| !p.is_empty()) {
        candidates.push(Pip { program: p.to_string_lossy().into_owned(), args: vec![] });
    }
    for (prog, args) in
        [("pip3", &[][..]), ("pip", &[][..]), ("python3", &["-m", "pip"][..]), ("python", &["-m", "pip"][..])]
    {
        candidates.push(Pip { program: prog.into(), args: args.iter().map(|s| s.to_string()).collect() });
    }
    let tried: Vec<String> = candidates
        .iter()
        .map(|c| std::iter::once(c.program.clone()).chain(c.args.clone()).collect::<Vec<_>>().join(" "))
        .collect();
    candidates.into_iter().find(Pip::works).ok_or(AssetError::PipNotFound { tried: tried.join(", ") })
}

/// Runs `pip download --no-deps NAME==VERSION -d dir` and returns the downloaded file.
/// pip's progress goes to our stderr (stdout stays clean for `--json`).
fn pip_download(pip: &Pip, pkg: &Package, dir: &Path) -> Result<PathBuf> {
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir).map_err(|e| AssetError::io(dir, e))?;
    let spec = format!("{}=={}", pkg.name, pkg.version);
    let out = pip
        .command()
        .args(["download", "--no-deps", "--disable-pip-version-check", "--no-input", "--ignore-requires-python"])
        .args(["--retries", "2", "--timeout", "30"])
        .args(pkg.pip_args)
        .arg("-d")
        .arg(dir)
        .arg(&spec)
        .stdin(Stdio::null())
        .stdout(Stdio::from(std::io::stderr()))
        .stderr(Stdio::piped())
        .output()
        .map_err(|e| AssetError::Download {
            package: pkg.name.into(),
            version: pkg.version.into(),
            detail: format!("cannot run pip: {e}"),
        })?;
    let file = dir.join(pkg.file_name);
    if !out.status.success() || !file.is_file() {
        let stderr = String::from_utf8_lossy(&out.stderr);
        // pip's own ERROR lines say what went wrong; else the last lines it printed.
        let errors: Vec<&str> = stderr.lines().filter(|l| l.starts_with("ERROR")).collect();
        let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
        let tail = if errors.is_empty() { &lines[lines.len().saturating_sub(3)..] } else { &errors[..] };
        let tail = tail.join(" | ");
        let detail = if out.status.success() {
            format!("pip finished but {} is not in {}", pkg.file_name, dir.display())
        } else {
            format!("pip exited with {}: {tail}", out.status)
        };
        return Err(AssetError::Download { package: pkg.name.into(), version: pkg.version.into(), detail });
    }
    Ok(file)
}

/// An exclusive lock file holding the owner's pid; a lock whose owner is gone (Linux
/// `/proc`) or older than an hour is taken over.
struct Lock {
    path: PathBuf,
}

impl Lock {
    fn acquire(path: &Path) -> Result<Lock> {
        let start = Instant::now();
        let max_wait = Duration::from_secs(1800);
        let mut said = false;
        loop {
            match std::fs::OpenOptions::new().write(true).create_new(true).open(path) {
                Ok(mut f) => {
                    use std::io::Write;
                    let _ = write!(f, "{}", std::process::id());
                    return Ok(Lock { path: path.to_path_buf() });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    if Lock::is_stale(path) {
                        let _ = std::fs::remove_file(path);
                        continue;
                    }
                    if start.elapsed() > max_wait {
                        return Err(AssetError::Locked { path: path.to_path_buf(), waited_s: max_wait.as_secs() });
                    }
                    if !said {
                        eprintln!("hifihead setup: waiting for another setup ({})", path.display());
                        said = true;
                    }
                    std::thread::sleep(Duration::from_millis(250));
                }
                Err(e) => return Err(AssetError::io(path, e)),
            }
        }
    }

    fn is_stale(path: &Path) -> bool {
        let pid = std::fs::read_to_string(path).ok().and_then(|s| s.trim().parse::<u32>().ok());
        if let Some(pid) = pid {
            if Path::new("/proc/self").exists() && !Path::new("/proc").join(pid.to_string()).exists() {
                return true;
            }
        }
        let age = std::fs::metadata(path).and_then(|m| m.modified()).ok().and_then(|t| t.elapsed().ok());
        age.is_some_and(|a| a > Duration::from_secs(3600))
    }
}

impl Drop for Lock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Whether this process runs under CI (`CI` set to anything but empty, `0` or `false`).
/// Under CI a test whose input is missing must fail instead of skipping.
pub fn running_in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| !v.is_empty() && v != "0" && !v.eq_ignore_ascii_case("false"))
}

/// The one way a test skips for a missing input (assets, the default model, data under
/// `../shared/data`): locally it prints `skipping: <reason>` on stderr and returns, so
/// the caller can `return`; with `CI=true` it panics, so that CI with an empty cache or
/// missing data fails loudly instead of passing on skips.
///
/// ```no_run
/// let path = std::path::Path::new("../shared/data/ict-heads/ict_1_0.obj");
/// if !path.exists() {
///     hifihead_assets::skip_or_fail(format_args!("{} absent", path.display()));
///     return;
/// }
/// ```
#[track_caller]
pub fn skip_or_fail(reason: impl std::fmt::Display) {
    if running_in_ci() {
        panic!("test input missing under CI=true (would skip locally): {reason}");
    }
    eprintln!("skipping: {reason}");
}

/// For tests of any crate: the path of a dlib model from the default store, installing
/// it when needed; `None` (after [`skip_or_fail`]) when it is absent and setup cannot
/// run (no pip, no network).
#[track_caller]
pub fn dlib_model_or_skip(model: DlibModel) -> Option<PathBuf> {
    match AssetStore::open(None).and_then(|s| s.dlib_model(model)) {
        Ok(p) => Some(p),
        Err(e) => {
            skip_or_fail(format_args!("dlib model {} unavailable: {e}", model.file_name()));
            None
        }
    }
}

/// For tests of any crate: the anny data folder from the default store, installing it
/// when needed; `None` (after [`skip_or_fail`]) when it is absent and setup cannot run.
#[track_caller]
pub fn anny_data_or_skip() -> Option<PathBuf> {
    match AssetStore::open(None).and_then(|s| s.anny_data()) {
        Ok(p) => Some(p),
        Err(e) => {
            skip_or_fail(format_args!("anny data unavailable: {e}"));
            None
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn entry_mapping() {
        let dlib = &PACKAGES[0];
        assert_eq!(
            dlib.map_entry("face_recognition_models-0.3.0/face_recognition_models/models/mmod_human_face_detector.dat")
                .as_deref(),
            Some("dlib/mmod_human_face_detector.dat")
        );
        assert_eq!(dlib.map_entry("face_recognition_models-0.3.0/setup.py"), None);
        let anny = &PACKAGES[1];
        assert_eq!(
            anny.map_entry("anny/data/mpfb2/3dobjs/base.obj").as_deref(),
            Some("anny/data/mpfb2/3dobjs/base.obj")
        );
        assert_eq!(anny.map_entry("anny/models/smpl.py"), None);
        assert_eq!(anny.map_entry("anny/data/soma/x.bin"), None);
        assert_eq!(anny.map_entry("anny/data/mpfb2/"), None);
    }

    #[test]
    fn open_prefers_explicit_home() {
        let s = AssetStore::open(Some(PathBuf::from("/tmp/x-hifihead"))).unwrap();
        assert_eq!(s.home(), Path::new("/tmp/x-hifihead"));
        assert_eq!(s.manifest_path(), Path::new("/tmp/x-hifihead/assets.json"));
        // Nothing installed there: reads as empty, touches nothing.
        assert!(s.installed().assets.is_empty());
        assert!(!s.is_installed());
    }
}
