//! The default-model cache in `$HIFIHEAD_HOME/models/`, keyed by what built the model.
//!
//! The key ([`default_model_key`]) is the sha256 of a text naming everything the
//! saved bytes depend on: [`BUILDER_VERSION`] (the construction code; a test ties it
//! to the bytes of the quick build), the model-file format version, the name, version
//! and pinned sha256 of every asset package (the MakeHuman data and the dlib models of
//! the landmark embedding), the complete [`BuildOptions`] and whether the landmark
//! embedding is detected. A cached file whose key differs is never reused, so no
//! hand-bumped number can let a stale model through.
//!
//! File names carry the first 16 hex digits of the key:
//!
//! ```text
//! models/default-<key16>.safetensors                           the default model (full build, seed 0)
//! models/build-default-seed<S>[-quick]-<key16>.safetensors     `model build-default --seed S [--quick]`
//! ```
//!
//! The full key and the builder version are stored in the model metadata
//! (`cache_key`, `builder_version`); `hifihead model info` prints them.
//! [`remove_stale_models`] (run by `hifihead setup`) deletes default models of other
//! keys, including the legacy `default-v1` … `default-v4` files.

use std::fmt;
use std::path::{Path, PathBuf};

use hifihead_assets::AssetStore;
use hifihead_morph::MorphableModel;
use sha2::Digest;

use crate::default_model::{build_default_model, use_detected_landmarks, BUILDER_VERSION};
use crate::{BuildError, BuildOptions, Result};

/// The sha256 (lower-case hex) identifying a default-model build.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct ModelKey(String);

impl ModelKey {
    /// The 64 hex digits.
    pub fn hex(&self) -> &str {
        &self.0
    }
    /// The first 16 hex digits, used in file names.
    pub fn short(&self) -> &str {
        &self.0[..16]
    }
}

impl fmt::Display for ModelKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// The options of a `model build-default` preset: [`BuildOptions::quick`] or
/// [`BuildOptions::full`] for `seed`. The default model is `preset(0, false)`.
pub fn preset(seed: u64, quick: bool) -> BuildOptions {
    if quick {
        BuildOptions::quick(seed)
    } else {
        BuildOptions::full(seed)
    }
}

/// The text that [`default_model_key`] hashes (one `name = value` per line), for
/// builds with `opts`: readable, so a changed key can be explained.
pub fn key_text(opts: &BuildOptions) -> String {
    let mut s = String::from("hifihead default model\n");
    s += &format!("builder_version = {BUILDER_VERSION}\n");
    s += &format!("model_format = {} {}\n", hifihead_morph::file::FORMAT_NAME, hifihead_morph::file::FORMAT_VERSION);
    for p in hifihead_assets::PACKAGES {
        s += &format!("asset = {} {} sha256:{}\n", p.name, p.version, p.sha256);
    }
    // BuildOptions holds numbers, booleans and strings only: serialisation cannot fail.
    let options = serde_json::to_string(opts).unwrap_or_else(|e| format!("unserialisable options: {e}"));
    s += &format!("options = {options}\n");
    s += &format!("landmarks = {}\n", if opts.detects_landmarks() { "detected" } else { "hand-picked" });
    s
}

/// The cache key of a build with `opts` (see the module docs).
pub fn default_model_key(opts: &BuildOptions) -> ModelKey {
    let digest = sha2::Sha256::digest(key_text(opts).as_bytes());
    ModelKey(digest.iter().map(|b| format!("{b:02x}")).collect())
}

/// The key of the default model (`preset(0, false)`).
pub fn current_default_key() -> ModelKey {
    default_model_key(&preset(0, false))
}

/// File name of the cached build of `preset(seed, quick)`.
fn file_name(seed: u64, quick: bool) -> String {
    let key = default_model_key(&preset(seed, quick));
    if seed == 0 && !quick {
        format!("default-{}.safetensors", key.short())
    } else {
        format!("build-default-seed{seed}{}-{}.safetensors", if quick { "-quick" } else { "" }, key.short())
    }
}

/// Cache path of the default model: `$HIFIHEAD_HOME/models/default-<key16>.safetensors`.
pub fn default_model_path(store: &AssetStore) -> PathBuf {
    store.models_dir().join(file_name(0, false))
}

/// Cache path of `model build-default --seed seed [--quick]` (the default model's
/// path for seed 0, full build).
pub fn cached_model_path(store: &AssetStore, seed: u64, quick: bool) -> PathBuf {
    store.models_dir().join(file_name(seed, quick))
}

/// Builds `opts` from the store's assets: the model, with the detected landmark
/// embedding for full builds, and `cache_key` / `builder_version` in its metadata.
pub fn build_keyed(store: &AssetStore, opts: &BuildOptions) -> Result<MorphableModel> {
    let anny =
        store.anny_data().map_err(|source| BuildError::Assets { what: "default model", source: Box::new(source) })?;
    let mut model = build_default_model(&anny, opts)?;
    if opts.detects_landmarks() {
        use_detected_landmarks(&mut model, store)?;
    }
    if let Some(meta) = model.metadata.as_object_mut() {
        meta.insert("cache_key".into(), default_model_key(opts).hex().into());
        meta.insert("builder_version".into(), BUILDER_VERSION.into());
    }
    Ok(model)
}

fn save(model: &MorphableModel, path: &Path) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| BuildError::io(dir, e))?;
    }
    model.save(path)?;
    Ok(())
}

/// Builds the default model into the cache unless it is already there; returns its path.
pub fn ensure_default_model(store: &AssetStore) -> Result<PathBuf> {
    let path = default_model_path(store);
    if path.exists() {
        return Ok(path);
    }
    let model = build_keyed(store, &preset(0, false))?;
    save(&model, &path)?;
    Ok(path)
}

/// `model build-default`: builds `preset(seed, quick)` into `out`, or into the cache
/// when `out` is `None` (reusing a cached file of the same key). Returns the path, the
/// model and whether it came from the cache.
pub fn build_default_cached(
    store: &AssetStore,
    out: Option<&Path>,
    seed: u64,
    quick: bool,
) -> Result<(PathBuf, MorphableModel, bool)> {
    let path = out.map_or_else(|| cached_model_path(store, seed, quick), Path::to_path_buf);
    if out.is_none() && path.exists() {
        let m = MorphableModel::load(&path)?;
        return Ok((path, m, true));
    }
    let model = build_keyed(store, &preset(seed, quick))?;
    save(&model, &path)?;
    Ok((path, model, false))
}

/// Whether `name` is a cached default-model file that the current code would not
/// produce: `default-*.safetensors` other than the current default model (this
/// includes the legacy `default-v<N>[-seed…].safetensors`), or
/// `build-default-seed<S>[-quick]-<key16>.safetensors` whose key is not the current
/// one for that seed; `<model>.rpb.safetensors` (its regional bases) when `<model>`
/// is stale.
pub fn is_stale_model_name(name: &str) -> bool {
    let Some(stem) = name.strip_suffix(".safetensors") else { return false };
    // The regional bases beside a model (`<model>.rpb.safetensors`) go with it.
    if let Some(model) = stem.strip_suffix(".rpb") {
        return is_stale_model_name(&format!("{model}.safetensors"));
    }
    if stem.starts_with("default-") {
        return name != file_name(0, false);
    }
    let Some(rest) = stem.strip_prefix("build-default-seed") else { return false };
    let Some((head, _key)) = rest.rsplit_once('-') else { return false };
    let (seed, quick) = match head.strip_suffix("-quick") {
        Some(s) => (s, true),
        None => (head, false),
    };
    match seed.parse::<u64>() {
        Ok(seed) => name != file_name(seed, quick),
        Err(_) => false,
    }
}

/// Deletes the stale cached default models ([`is_stale_model_name`]) in the store's
/// models folder and returns their paths (sorted). A missing folder holds nothing.
pub fn remove_stale_models(store: &AssetStore) -> Result<Vec<PathBuf>> {
    let dir = store.models_dir();
    let entries = match std::fs::read_dir(&dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(BuildError::io(&dir, e)),
    };
    let mut stale = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| BuildError::io(&dir, e))?;
        let path = entry.path();
        if path.is_file() && entry.file_name().to_str().is_some_and(is_stale_model_name) {
            stale.push(path);
        }
    }
    stale.sort();
    for p in &stale {
        std::fs::remove_file(p).map_err(|e| BuildError::io(p, e))?;
    }
    Ok(stale)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn key_depends_on_every_input() {
        let base = default_model_key(&preset(0, false));
        assert_eq!(base.hex().len(), 64);
        assert!(base.hex().bytes().all(|b| b.is_ascii_hexdigit() && !b.is_ascii_uppercase()));
        assert_eq!(base, current_default_key());
        assert_eq!(base, default_model_key(&preset(0, false)), "the key must be a pure function");
        let mut others = vec![default_model_key(&preset(1, false)), default_model_key(&preset(0, true))];
        let mut o = preset(0, false);
        o.identities += 1;
        others.push(default_model_key(&o));
        let mut o = preset(0, false);
        o.algorithm1.m += 1;
        others.push(default_model_key(&o));
        let mut o = preset(0, false);
        o.albedo_size = 256;
        others.push(default_model_key(&o));
        for k in &others {
            assert_ne!(k, &base);
        }
        let text = key_text(&preset(0, false));
        assert!(text.contains(&format!("builder_version = {BUILDER_VERSION}\n")), "{text}");
        for p in hifihead_assets::PACKAGES {
            assert!(text.contains(p.sha256), "{text} lacks the sha256 of {}", p.name);
        }
        assert!(
            text.contains("landmarks = detected") && key_text(&preset(0, true)).contains("landmarks = hand-picked")
        );
    }

    #[test]
    fn stale_names() {
        let current = file_name(0, false);
        assert!(current.starts_with("default-") && current.len() == "default-.safetensors".len() + 16, "{current}");
        assert!(!is_stale_model_name(&current));
        let quick = file_name(7, true);
        assert!(quick.starts_with("build-default-seed7-quick-"), "{quick}");
        assert!(!is_stale_model_name(&quick));
        assert!(!is_stale_model_name(&file_name(3, false)));
        // Regional bases beside a model share its fate.
        let rpb = hifihead_morph::rpb::beside_model(std::path::Path::new(&current));
        assert!(!is_stale_model_name(&rpb.display().to_string()));
        assert!(is_stale_model_name("default-0123456789abcdef.rpb.safetensors"));
        assert!(!is_stale_model_name("mine.rpb.safetensors"));
        for legacy in [
            "default-v1.safetensors",
            "default-v4.safetensors",
            "default-v4-seed7-quick.safetensors",
            "default-0123456789abcdef.safetensors",
            "build-default-seed7-quick-0123456789abcdef.safetensors",
            "build-default-seed3-0123456789abcdef.safetensors",
        ] {
            assert!(is_stale_model_name(legacy), "{legacy} must be stale");
        }
        for other in
            ["mine.safetensors", "default-v4.safetensors.tmp", "build-default-seedX-0123.safetensors", "notes.txt"]
        {
            assert!(!is_stale_model_name(other), "{other} is not ours to remove");
        }
    }

    #[test]
    fn remove_stale_keeps_current_and_foreign_files() {
        let dir = tempfile::tempdir().unwrap();
        let store = AssetStore::open(Some(dir.path().to_path_buf())).unwrap();
        assert!(remove_stale_models(&store).unwrap().is_empty(), "no models folder: nothing to remove");
        let models = store.models_dir();
        std::fs::create_dir_all(&models).unwrap();
        let keep = [file_name(0, false), file_name(7, true), "mine.safetensors".to_string()];
        let gone = [
            "default-v1.safetensors",
            "default-v4.safetensors",
            "build-default-seed7-quick-00000000deadbeef.safetensors",
        ];
        for n in keep.iter().map(String::as_str).chain(gone) {
            std::fs::write(models.join(n), b"x").unwrap();
        }
        let removed = remove_stale_models(&store).unwrap();
        let mut want: Vec<PathBuf> = gone.iter().map(|n| models.join(n)).collect();
        want.sort();
        assert_eq!(removed, want);
        for n in &keep {
            assert!(models.join(n).exists(), "{n} must be kept");
        }
        for n in gone {
            assert!(!models.join(n).exists(), "{n} must be removed");
        }
    }

    #[test]
    fn anny_package_is_the_pinned_one() {
        let anny = hifihead_assets::PACKAGES.iter().find(|p| p.name == "anny").unwrap();
        assert_eq!(crate::template::ANNY_PACKAGE, format!("{}=={}", anny.name, anny.version));
    }
}
