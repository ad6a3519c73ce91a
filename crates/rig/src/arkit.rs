//! ARKit blendshape recordings: the CSV that face-capture apps (Live Link Face and
//! others) write — a time column and one column per blendshape, values 0–1.
//!
//! * The time column is the first one named `Timecode`, `Time`, `Timestamp` or
//!   `Seconds` (any case). A value is either seconds (`12.5`), `HH:MM:SS.sss`, or a
//!   SMPTE-style timecode `HH:MM:SS:FF[.fff]` at [`ReadOptions::fps`] frames per second
//!   (Live Link Face's format; the fraction is of a frame). Times are made relative to
//!   the first row and must not decrease.
//! * Blendshape columns match the 52 ARKit names regardless of case (`EyeBlinkLeft`
//!   and `eyeBlinkLeft` are the same). Other columns (`BlendShapeCount`, head and eye
//!   rotations, ...) are ignored with a warning; ARKit names the file lacks stay 0,
//!   also with a warning. A file with none of the 52 is an error.
//! * Every row must have as many fields as the header and every value must be a
//!   number; values are clamped to [0, 1] (a warning counts how many were outside).
//!   Errors name the file and the 1-based line.

use std::path::{Path, PathBuf};

use hifihead_morph::ARKIT_BLENDSHAPES;

use crate::{Result, RigError};

/// Options of [`read_csv`].
#[derive(Clone, Copy, Debug)]
pub struct ReadOptions {
    /// Frame rate of `HH:MM:SS:FF` timecodes.
    pub fps: f64,
}

impl Default for ReadOptions {
    fn default() -> Self {
        ReadOptions { fps: 60.0 }
    }
}

/// A recording of ARKit blendshape weights.
#[derive(Clone, Debug, PartialEq)]
pub struct Recording {
    /// The ARKit names present, in the file's column order (Apple's spelling).
    pub names: Vec<String>,
    /// Seconds from the first row.
    pub times_s: Vec<f32>,
    /// One row per time: a weight per name in `names`.
    pub weights: Vec<Vec<f32>>,
    pub warnings: Vec<String>,
}

impl Recording {
    /// Duration in seconds.
    pub fn duration_s(&self) -> f32 {
        self.times_s.last().copied().unwrap_or(0.0)
    }

    /// The weight of `name` in row `row` (0 when the recording lacks the name).
    pub fn weight(&self, row: usize, name: &str) -> f32 {
        self.names.iter().position(|n| n == name).and_then(|k| self.weights.get(row).map(|r| r[k])).unwrap_or(0.0)
    }
}

fn err(path: &Path, line: usize, reason: impl Into<String>) -> RigError {
    RigError::Recording { path: path.to_path_buf(), line, reason: reason.into() }
}

/// Parses a time value: seconds, `HH:MM:SS.sss` or `HH:MM:SS:FF[.fff]`.
pub fn parse_time(text: &str, fps: f64) -> Option<f64> {
    let t = text.trim();
    if let Ok(s) = t.parse::<f64>() {
        return s.is_finite().then_some(s);
    }
    let parts: Vec<&str> = t.split(':').collect();
    let num = |s: &str| s.trim().parse::<f64>().ok().filter(|v| v.is_finite() && *v >= 0.0);
    match parts.len() {
        3 => Some(num(parts[0])? * 3600.0 + num(parts[1])? * 60.0 + num(parts[2])?),
        4 => {
            let frames = num(parts[3])?;
            if fps <= 0.0 {
                return None;
            }
            Some(num(parts[0])? * 3600.0 + num(parts[1])? * 60.0 + num(parts[2])? + frames / fps)
        }
        _ => None,
    }
}

/// Reads a recording from `path`.
pub fn read_csv(path: &Path, opts: &ReadOptions) -> Result<Recording> {
    let bytes = std::fs::read(path).map_err(|source| RigError::Io { path: path.to_path_buf(), source })?;
    parse_csv(&bytes, path, opts)
}

/// Parses recording bytes (`path` only names the source in errors).
pub fn parse_csv(bytes: &[u8], path: &Path, opts: &ReadOptions) -> Result<Recording> {
    let mut reader =
        csv::ReaderBuilder::new().has_headers(false).flexible(true).trim(csv::Trim::All).from_reader(bytes);
    let mut records = reader.records();
    let header = match records.next() {
        None => {
            return Err(err(path, 1, "empty file: expected a header row (a time column and ARKit blendshape names)"))
        }
        Some(r) => r.map_err(|e| err(path, 1, format!("unreadable header: {e}")))?,
    };
    let fields: Vec<String> = header.iter().map(|s| s.trim_start_matches('\u{feff}').to_string()).collect();
    let time_col = fields
        .iter()
        .position(|f| ["timecode", "time", "timestamp", "seconds"].contains(&f.to_ascii_lowercase().as_str()))
        .ok_or_else(|| err(path, 1, "no time column (Timecode, Time, Timestamp or Seconds)"))?;
    let mut columns: Vec<(usize, String)> = Vec::new();
    let mut ignored = Vec::new();
    for (i, f) in fields.iter().enumerate() {
        if i == time_col {
            continue;
        }
        match ARKIT_BLENDSHAPES.iter().find(|n| n.eq_ignore_ascii_case(f)) {
            Some(n) => {
                if columns.iter().any(|(_, c)| c == n) {
                    return Err(err(path, 1, format!("blendshape '{n}' appears twice")));
                }
                columns.push((i, (*n).to_string()));
            }
            None => ignored.push(f.clone()),
        }
    }
    if columns.is_empty() {
        return Err(err(
            path,
            1,
            format!("none of the 52 ARKit blendshape names is a column (columns: {})", fields.join(", ")),
        ));
    }
    let mut warnings = Vec::new();
    if !ignored.is_empty() {
        warnings.push(format!(
            "{}: ignored {} column(s) that are not ARKit blendshapes: {}",
            path.display(),
            ignored.len(),
            ignored.join(", ")
        ));
    }
    let missing: Vec<&str> =
        ARKIT_BLENDSHAPES.iter().copied().filter(|n| !columns.iter().any(|(_, c)| c == n)).collect();
    if !missing.is_empty() {
        warnings.push(format!(
            "{}: {} ARKit blendshape(s) absent, held at 0: {}",
            path.display(),
            missing.len(),
            missing.join(", ")
        ));
    }
    let mut times = Vec::new();
    let mut weights = Vec::new();
    let mut clamped = 0usize;
    let mut t0 = None;
    for rec in records {
        let rec = rec.map_err(|e| {
            let line = e.position().map_or(0, |p| p.line() as usize);
            err(path, line, format!("unreadable row: {e}"))
        })?;
        let line = rec.position().map_or(0, |p| p.line() as usize);
        if rec.iter().all(|f| f.is_empty()) {
            continue;
        }
        if rec.len() != fields.len() {
            return Err(err(path, line, format!("{} fields, the header has {}", rec.len(), fields.len())));
        }
        let t = parse_time(&rec[time_col], opts.fps).ok_or_else(|| {
            err(path, line, format!("bad time '{}' in column '{}'", &rec[time_col], fields[time_col]))
        })?;
        let start = *t0.get_or_insert(t);
        let rel = t - start;
        if let Some(&prev) = times.last() {
            if (rel as f32) < prev {
                return Err(err(path, line, format!("time goes backwards ({} after {prev:.4} s)", &rec[time_col])));
            }
        }
        let mut row = Vec::with_capacity(columns.len());
        for (i, name) in &columns {
            let v: f32 = rec[*i]
                .parse::<f32>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| err(path, line, format!("bad number '{}' for {name}", &rec[*i])))?;
            if !(0.0..=1.0).contains(&v) {
                clamped += 1;
            }
            row.push(v.clamp(0.0, 1.0));
        }
        times.push(rel as f32);
        weights.push(row);
    }
    if times.is_empty() {
        return Err(err(path, 2, "no data rows after the header"));
    }
    if clamped > 0 {
        warnings.push(format!("{}: {clamped} value(s) outside 0–1 were clamped", path.display()));
    }
    Ok(Recording { names: columns.into_iter().map(|(_, n)| n).collect(), times_s: times, weights, warnings })
}

/// Where a recording came from, for messages.
pub fn describe(path: &Path, rec: &Recording) -> String {
    format!(
        "{}: {} frames over {:.2} s, {} ARKit blendshapes",
        PathBuf::from(path).display(),
        rec.times_s.len(),
        rec.duration_s(),
        rec.names.len()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Recording> {
        parse_csv(text.as_bytes(), Path::new("rec.csv"), &ReadOptions::default())
    }

    #[test]
    fn reads_live_link_face_rows() {
        let text = "Timecode,BlendShapeCount,EyeBlinkLeft,JawOpen,HeadYaw\n\
                    16:43:19:30.000,61,0.1,0.5,0.01\n\
                    16:43:19:31.500,61,1.0,0.25,0.02\n\
                    16:43:20:00.000,61,1.02,0.0,0.02\n";
        let r = parse(text).unwrap();
        assert_eq!(r.names, vec!["eyeBlinkLeft", "jawOpen"]);
        assert_eq!(r.times_s.len(), 3);
        assert!((r.times_s[1] - 1.5 / 60.0).abs() < 1e-6);
        assert!((r.times_s[2] - 0.5).abs() < 1e-6, "{:?}", r.times_s);
        assert_eq!(r.weight(2, "eyeBlinkLeft"), 1.0);
        assert_eq!(r.weight(1, "jawOpen"), 0.25);
        assert_eq!(r.weight(1, "mouthSmileLeft"), 0.0);
        assert!(r.warnings.iter().any(|w| w.contains("BlendShapeCount") && w.contains("HeadYaw")));
        assert!(r.warnings.iter().any(|w| w.contains("clamped")));
    }

    #[test]
    fn malformed_files_name_the_line() {
        let cases = [
            ("", 1, "empty"),
            ("Frame,EyeBlinkLeft\n0,1\n", 1, "no time column"),
            ("Time,Foo,Bar\n0,1,2\n", 1, "none of the 52"),
            ("Time,jawOpen\n0,0.1\n0.1\n", 3, "fields"),
            ("Time,jawOpen\n0,0.1\n0.1,abc\n", 3, "bad number"),
            ("Time,jawOpen\n0,0.1\nnoon,0.2\n", 3, "bad time"),
            ("Time,jawOpen\n1,0.1\n0.5,0.2\n", 3, "backwards"),
            ("Time,jawOpen\n", 2, "no data rows"),
            ("Time,jawOpen,JawOpen\n0,1,1\n", 1, "twice"),
        ];
        for (text, line, what) in cases {
            match parse(text) {
                Err(RigError::Recording { line: l, reason, .. }) => {
                    assert_eq!(l, line, "{text:?}: {reason}");
                    assert!(reason.contains(what), "{text:?}: {reason}");
                }
                other => panic!("{text:?}: expected an error, got {other:?}"),
            }
        }
    }

    #[test]
    fn time_formats() {
        assert_eq!(parse_time("12.5", 60.0), Some(12.5));
        assert_eq!(parse_time("00:01:02.5", 60.0), Some(62.5));
        assert_eq!(parse_time("00:00:01:30", 60.0), Some(1.5));
        assert_eq!(parse_time("00:00:01:30", 30.0), Some(2.0));
        assert_eq!(parse_time("1:2", 60.0), None);
        assert_eq!(parse_time("nan", 60.0), None);
    }
}
