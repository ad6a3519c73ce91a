//! Shared CLI plumbing: context, errors with exit codes, logging, output.

use std::io::IsTerminal;
use std::path::PathBuf;

/// What every command gets: output mode and the asset home.
#[derive(Debug, Clone)]
#[allow(dead_code)]
pub struct Ctx {
    pub json: bool,
    pub home: Option<PathBuf>,
}

impl Ctx {
    pub fn new(json: bool, home: Option<PathBuf>) -> Self {
        Ctx { json, home }
    }

    /// Whether progress bars may be drawn (stderr is a terminal and not in JSON mode
    /// is irrelevant: bars go to stderr, so only the terminal matters).
    #[allow(dead_code)]
    pub fn progress_enabled(&self) -> bool {
        std::io::stderr().is_terminal()
    }

    /// A progress bar on stderr, hidden when stderr is not a terminal.
    #[allow(dead_code)]
    pub fn progress(&self, len: u64, msg: &str) -> indicatif::ProgressBar {
        if !self.progress_enabled() {
            return indicatif::ProgressBar::hidden();
        }
        let pb = indicatif::ProgressBar::new(len);
        pb.set_style(
            indicatif::ProgressStyle::with_template("{msg:>12} [{bar:40}] {pos}/{len} {elapsed_precise}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        pb.set_message(msg.to_string());
        pb
    }
}

/// One progress bar per stage of a staged job (`hifihead build`) on stderr, when stderr
/// is a terminal: a stage's bar runs while it works (a bar with its steps when it reports
/// them, the optimisation's iterations; a spinner otherwise) and stays behind with its
/// time when the next begins. When stderr is not a terminal, one plain line per stage.
pub struct StageBars {
    prefix: &'static str,
    count: usize,
    enabled: bool,
    current: Option<indicatif::ProgressBar>,
}

impl StageBars {
    pub fn new(ctx: &Ctx, prefix: &'static str, count: usize) -> Self {
        StageBars { prefix, count, enabled: ctx.progress_enabled(), current: None }
    }

    /// Stage `index` (of `count`) named `name` begins, doing `message`.
    pub fn stage(&mut self, index: usize, name: &str, message: &str) {
        self.finish_current();
        if !self.enabled {
            eprintln!("{}: {message}", self.prefix);
            return;
        }
        let pb = indicatif::ProgressBar::new_spinner();
        pb.set_style(
            indicatif::ProgressStyle::with_template("[{prefix}] {spinner} {msg} {elapsed_precise}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
        );
        pb.set_prefix(format!("{}/{} {name:<7}", index + 1, self.count));
        pb.set_message(message.to_string());
        pb.enable_steady_tick(std::time::Duration::from_millis(120));
        self.current = Some(pb);
    }

    /// `done` of `total` steps of the current stage: its spinner becomes a bar.
    pub fn step(&mut self, done: usize, total: usize) {
        let Some(pb) = &self.current else { return };
        if pb.length() != Some(total as u64) {
            pb.set_length(total as u64);
            pb.set_style(
                indicatif::ProgressStyle::with_template("[{prefix}] [{bar:30}] {pos}/{len} {msg} {elapsed_precise}")
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
                    .progress_chars("=> "),
            );
        }
        pb.set_position(done as u64);
    }

    fn finish_current(&mut self) {
        if let Some(pb) = self.current.take() {
            let secs = pb.elapsed().as_secs_f64();
            pb.set_style(
                indicatif::ProgressStyle::with_template("[{prefix}] {msg}")
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
            );
            pb.finish_with_message(format!("done in {secs:.1} s"));
        }
    }

    /// Ends the last stage's bar as done (dropping the bars instead leaves it where it stopped).
    pub fn finish(&mut self) {
        self.finish_current();
    }
}

impl Drop for StageBars {
    fn drop(&mut self) {
        if let Some(pb) = self.current.take() {
            pb.abandon();
        }
    }
}

/// A failure with its exit code: 1 processing failure, 2 bad usage or unreadable input.
#[derive(Debug)]
#[allow(dead_code)]
pub struct CliError {
    pub code: i32,
    pub error: anyhow::Error,
}

#[allow(dead_code)]
impl CliError {
    /// Exit 1: processing failed; the message names the stage and the reason.
    pub fn failure(error: impl Into<anyhow::Error>) -> Self {
        CliError { code: 1, error: error.into() }
    }
    /// Exit 2: bad usage or unreadable input.
    pub fn usage(error: impl Into<anyhow::Error>) -> Self {
        CliError { code: 2, error: error.into() }
    }
    /// Exit 1 with "not implemented yet: <stage>".
    pub fn not_implemented(stage: &str) -> Self {
        CliError::failure(anyhow::anyhow!("not implemented yet: {stage}"))
    }
    /// A pipeline error: exit 2 for bad usage (an existing OUT without `--force`), else 1.
    pub fn pipeline(e: hifihead_pipeline::PipelineError) -> Self {
        if e.is_usage() {
            CliError::usage(e)
        } else {
            CliError::failure(e)
        }
    }
    /// An evaluation error: exit 2 when an input is missing or unreadable, else 1.
    pub fn eval(e: hifihead_eval::EvalError) -> Self {
        if e.is_bad_input() {
            CliError::usage(e)
        } else {
            CliError::failure(e)
        }
    }
    /// A generator error: exit 2 for bad options or an unusable subject, else 1.
    pub fn synth(e: hifihead_synth::SynthError) -> Self {
        if e.is_bad_input() {
            CliError::usage(e)
        } else {
            CliError::failure(e)
        }
    }
}

/// The one output-path rule (`hifihead_pipeline::output::check_output`): exit 2 when
/// OUT holds something (a file, a folder with entries) and `--force` is not given.
pub fn check_output(out: &std::path::Path, force: bool) -> Result<(), CliError> {
    hifihead_pipeline::output::check_output(out, force).map_err(CliError::pipeline)
}

pub type CmdResult = Result<Outcome, CliError>;

/// What a successful command reports: the JSON document (printed with `--json`) and
/// the human-readable text (printed otherwise).
#[derive(Debug)]
pub struct Outcome {
    pub json: serde_json::Value,
    pub text: String,
}

impl Outcome {
    pub fn new(json: serde_json::Value, text: impl Into<String>) -> Self {
        Outcome { json, text: text.into() }
    }
}

/// Logs go to stderr through `tracing`; `RUST_LOG` overrides the level.
pub fn init_logging(verbose: u8) {
    let default = match verbose {
        0 => "warn,hifihead=info",
        1 => "info",
        _ => "debug",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_target(false)
        .without_time()
        .try_init();
}

/// Prints the outcome or the error and returns the exit code.
pub fn finish(result: CmdResult, ctx: &Ctx) -> i32 {
    match result {
        Ok(out) => {
            if ctx.json {
                print_stdout(&serde_json::to_string_pretty(&out.json).unwrap_or_else(|_| "{}".into()));
            } else if !out.text.is_empty() {
                print_stdout(&out.text);
            }
            0
        }
        Err(e) => {
            let message = error_message(&e.error);
            eprintln!("error: {message}");
            if ctx.json {
                let doc = serde_json::json!({"error": message, "exit_code": e.code});
                print_stdout(&doc.to_string());
            }
            e.code
        }
    }
}

/// The error and its causes, joined by ": ", leaving out a cause whose text the
/// message already holds (typed errors show their source in their own message and
/// also keep it as the `source()`).
pub fn error_message(e: &anyhow::Error) -> String {
    let mut message = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if message.contains(&text) {
            continue;
        }
        if !message.is_empty() {
            message.push_str(": ");
        }
        message.push_str(&text);
    }
    message
}

/// Writes one line to stdout; a closed pipe (`hifihead ... | head`) is not an error.
pub fn print_stdout(text: &str) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{text}").and_then(|_| out.flush());
}

/// Exit 2 unless `path` exists (an unreadable input is bad usage, DESIGN §7).
#[allow(dead_code)]
pub fn require_input(path: &std::path::Path, what: &str) -> Result<(), CliError> {
    match std::fs::metadata(path) {
        Ok(_) => Ok(()),
        Err(e) => Err(CliError::usage(anyhow::anyhow!("cannot read {what} {}: {e}", path.display()))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_message_keeps_each_cause_once() {
        // A typed error that shows its source in its message: the source is not repeated.
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
        let e = hifihead_capture::CaptureError::io("/x/capture.json", io);
        let e = hifihead_eval::EvalError::GroundTruth(e);
        assert_eq!(error_message(&anyhow::Error::new(e)), "eval: ground truth: /x/capture.json: no such file");
        // Context that does not repeat its cause: both appear.
        let e = anyhow::Error::new(std::io::Error::other("disk full")).context("setup: assets");
        assert_eq!(error_message(&e), "setup: assets: disk full");
    }
}
