//! Helpers shared by the CLI integration tests.
#![allow(clippy::unwrap_used, dead_code)]

use std::process::Output;

/// The exit code (-1 when killed by a signal).
pub fn code(o: &Output) -> i32 {
    o.status.code().unwrap_or(-1)
}

/// stdout holds exactly one JSON document (DESIGN §7); returns it.
pub fn json(o: &Output) -> serde_json::Value {
    let text = String::from_utf8_lossy(&o.stdout);
    let mut it = serde_json::Deserializer::from_str(&text).into_iter::<serde_json::Value>();
    let doc = it.next().unwrap_or_else(|| panic!("no JSON on stdout: {text:?}")).unwrap();
    assert!(it.next().is_none(), "more than one JSON document on stdout: {text}");
    doc
}

/// The asset home when the dlib models and the default model are installed; `None`
/// (after `skip_or_fail`) when they are not.
pub fn installed_home() -> Option<String> {
    let store = hifihead_assets::AssetStore::open(None).unwrap();
    if store.dlib_model(hifihead_assets::DlibModel::FaceDetector).is_err()
        || !hifihead_builder::default_model_path(&store).is_file()
    {
        hifihead_assets::skip_or_fail(format_args!(
            "dlib models or default model not installed in {} (run `hifihead setup`)",
            store.home().display()
        ));
        return None;
    }
    Some(store.home().to_str().unwrap().to_string())
}
