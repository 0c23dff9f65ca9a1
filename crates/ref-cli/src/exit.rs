//! Exit codes, so a script can tell a bad command line from bad input, damaged data, a full
//! disk, a busy folder and a bug without reading the message; and the one-line error message.
//!
//! An error's code comes from what it is, not from the command: a [`Usage`] error (an
//! argument the command line cannot mean, a `--shard` value, a flag a method cannot use, a
//! `--conditions` name that is neither preset nor file) is 2 like clap's own; a file that
//! fails its checksum or verification is 4 (`FormatError::Damaged`, `PublishError::Damaged`,
//! `TrainError::Damaged`); a folder locked by a running process is 6 (`FormatError::Locked`);
//! an output that could not be written is 5 (`FormatError::Write`, the one way files are
//! written; elsewhere an `std::io::Error` of no space, file too large, quota or a read-only
//! mount, or its operating-system code where a library kept only its text); a panic is 1.
//! Everything else (a missing, unreadable or malformed input, settings that contradict the
//! data or a previous run) is 3.

use std::error::Error as StdError;
use std::process::ExitCode;

use ref_dataset_format::FormatError;

/// What went wrong, as the process's exit status.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Code {
    /// A bug: the program panicked.
    Internal = 1,
    /// The command line: an unknown flag, a value out of range, arguments that do not go
    /// together.
    Usage = 2,
    /// An input: missing, unreadable, malformed, or not what the command needs.
    Input = 3,
    /// A file that fails its checksum or verification: a damaged archive or MCAP, a dataset
    /// altered since its manifest or with a malformed file of its own, a damaged training
    /// state.
    Damaged = 4,
    /// An output could not be written: no space left, no permission, a file in the way, a
    /// read-only file system.
    Output = 5,
    /// The output folder is locked by another running process; retry when it ends.
    Busy = 6,
}

impl From<Code> for ExitCode {
    fn from(c: Code) -> ExitCode {
        ExitCode::from(c as u8)
    }
}

/// The table printed under `ref-dataset --help` (and in the README and the manual page).
pub const HELP: &str = "\
Exit codes:
  0  success
  1  internal error: a bug (please report it with the command line)
  2  usage: an unknown flag, a value out of range, arguments that do not go together
  3  input error: a file missing, unreadable, malformed or not what the command needs
  4  damaged: a file fails its checksum or verification, or a dataset's own file is malformed
     (archive, MCAP, dataset folder, training state)
  5  output error: an output could not be written (no space, no permission, a file in the way)
  6  busy: the output folder is locked by another running process";

/// An error in the command line that clap's own checks cannot see (exit code 2).
#[derive(Debug)]
pub struct Usage(pub String);

impl std::fmt::Display for Usage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl StdError for Usage {}

/// A usage error with this message.
pub fn usage_error(message: impl Into<String>) -> anyhow::Error {
    anyhow::Error::new(Usage(message.into()))
}

/// `e`, a library's refusal of settings that came from the command line, as a usage error
/// (its message kept).
pub fn as_usage(e: impl Into<anyhow::Error>) -> anyhow::Error {
    usage_error(message(&e.into()))
}

/// Returns early with a usage error: `usage!("--flag {x}: ...")`.
macro_rules! usage {
    ($($arg:tt)*) => {
        return Err($crate::exit::usage_error(format!($($arg)*)))
    };
}
pub(crate) use usage;

/// The exit code of `e`.
pub fn code(e: &anyhow::Error) -> Code {
    if e.downcast_ref::<Usage>().is_some() {
        return Code::Usage;
    }
    e.chain().find_map(code_of_cause).unwrap_or(Code::Input)
}

fn code_of_format(f: &FormatError) -> Option<Code> {
    match f {
        FormatError::Damaged { .. } => Some(Code::Damaged),
        FormatError::Locked { .. } => Some(Code::Busy),
        FormatError::Write { .. } => Some(Code::Output),
        FormatError::Io { problem, .. } => code_of_os_text(problem),
        _ => None,
    }
}

fn code_of_cause(cause: &(dyn StdError + 'static)) -> Option<Code> {
    if cause.is::<Usage>() || cause.is::<ref_dataset_format::ShardError>() {
        return Some(Code::Usage);
    }
    if let Some(f) = cause.downcast_ref::<FormatError>() {
        return code_of_format(f);
    }
    if let Some(p) = cause.downcast_ref::<ref_publish::PublishError>() {
        return match p {
            ref_publish::PublishError::Damaged { .. } => Some(Code::Damaged),
            ref_publish::PublishError::Format(f) => code_of_format(f),
            ref_publish::PublishError::Io { problem, .. } => code_of_os_text(problem),
            ref_publish::PublishError::Invalid { .. } => None,
        };
    }
    if let Some(ev) = cause.downcast_ref::<ref_eval::EvalError>() {
        return match ev {
            ref_eval::EvalError::Format(f) => code_of_format(f),
            ref_eval::EvalError::Io { problem, .. } => code_of_os_text(problem),
            _ => None,
        };
    }
    #[cfg(feature = "train")]
    if let Some(t) = cause.downcast_ref::<ref_train::TrainError>() {
        return match t {
            ref_train::TrainError::Damaged { .. } => Some(Code::Damaged),
            ref_train::TrainError::Format(f) => code_of_format(f),
            ref_train::TrainError::Io { problem, .. } => code_of_os_text(problem),
            _ => None,
        };
    }
    if let Some(c) = cause.downcast_ref::<ref_capture::CaptureError>()
        && let ref_capture::CaptureError::Format(f) = c
    {
        return code_of_format(f);
    }
    if let Some(ref_methods::MethodError::Invalid { what, .. }) = cause.downcast_ref::<ref_methods::MethodError>()
        && what.starts_with("--")
    {
        // A flag the methods cannot use (`--weights is required for r2d2`, `--weights x=`).
        return Some(Code::Usage);
    }
    if let Some(ref_conditions::ConditionsError::Unknown(_)) = cause.downcast_ref::<ref_conditions::ConditionsError>() {
        return Some(Code::Usage);
    }
    if let Some(io) = cause.downcast_ref::<std::io::Error>() {
        use std::io::ErrorKind as K;
        return match io.kind() {
            K::StorageFull | K::FileTooLarge | K::QuotaExceeded | K::ReadOnlyFilesystem => Some(Code::Output),
            _ => io.raw_os_error().and_then(code_of_os_error),
        };
    }
    code_of_os_text(&cause.to_string())
}

/// The output errors of the operating system: ENOSPC, EFBIG, EROFS, EDQUOT (Linux numbers).
fn code_of_os_error(errno: i32) -> Option<Code> {
    matches!(errno, 27 | 28 | 30 | 122).then_some(Code::Output)
}

/// The same, where a library kept only the text of an `std::io::Error` ("... (os error 28)").
fn code_of_os_text(text: &str) -> Option<Code> {
    let (_, after) = text.rsplit_once("(os error ")?;
    let digits: String = after.chars().take_while(char::is_ascii_digit).collect();
    code_of_os_error(digits.parse().ok()?)
}

/// The error and its causes joined by ": ", leaving out a cause whose text the message so far
/// already ends with (library errors often show their source in their own text, so anyhow's
/// `{:#}` would repeat it: "scene is empty: ...: scene is empty: ...").
pub fn message(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if out.ends_with(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}

/// Runs `body`; a panic in it (or in a thread it joined) becomes one line, "error: internal
/// error: ...", and exit code 1. Set `RUST_BACKTRACE=1` for Rust's own report with a trace.
pub fn catching_panics(body: impl FnOnce() -> ExitCode + std::panic::UnwindSafe) -> ExitCode {
    if std::env::var_os("RUST_BACKTRACE").is_none() {
        std::panic::set_hook(Box::new(|info| {
            static ONCE: std::sync::Once = std::sync::Once::new();
            ONCE.call_once(|| {
                let what = info
                    .payload()
                    .downcast_ref::<&str>()
                    .map(|s| (*s).to_owned())
                    .or_else(|| info.payload().downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "a panic".to_owned());
                let at = info.location().map(|l| format!(" at {}:{}", l.file(), l.line())).unwrap_or_default();
                eprintln!(
                    "error: internal error (a bug in ref-dataset {}; please report it with the command line): \
                     {what}{at}",
                    env!("CARGO_PKG_VERSION")
                );
            });
        }));
    }
    std::panic::catch_unwind(body).unwrap_or_else(|_| Code::Internal.into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cause_already_in_the_message_is_not_repeated() {
        #[derive(Debug)]
        struct Inner;
        impl std::fmt::Display for Inner {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("inner problem")
            }
        }
        impl StdError for Inner {}
        #[derive(Debug)]
        struct Outer(Inner);
        impl std::fmt::Display for Outer {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "f.obj: {}", self.0)
            }
        }
        impl StdError for Outer {
            fn source(&self) -> Option<&(dyn StdError + 'static)> {
                Some(&self.0)
            }
        }
        let e = anyhow::Error::new(Outer(Inner)).context("loading f.obj");
        assert_eq!(message(&e), "loading f.obj: f.obj: inner problem");
        let plain = anyhow::anyhow!("no such file").context("reading x");
        assert_eq!(message(&plain), "reading x: no such file");
    }

    #[test]
    fn codes_follow_what_the_error_is_through_context_and_wrappers() {
        let io = |e: std::io::Error| anyhow::Error::new(e).context("writing out.png");
        let damaged = FormatError::Damaged { path: "d".into(), problem: "a.png altered".into() };
        let locked = FormatError::Locked { path: "d".into(), problem: "in use".into() };
        let full =
            FormatError::Io { path: "d/a.png".into(), problem: "cannot write: No space left (os error 28)".into() };
        let missing = FormatError::Io { path: "d/a.png".into(), problem: "No such file (os error 2)".into() };
        let cases: Vec<(anyhow::Error, Code)> = vec![
            (usage_error("--out x: give a .tar.zst"), Code::Usage),
            (usage_error("--out x").context("publish"), Code::Usage),
            (as_usage(anyhow::anyhow!("a").context("b")), Code::Usage),
            (anyhow::Error::new(damaged).context("the dataset does not match"), Code::Damaged),
            (anyhow::Error::new(ref_eval::EvalError::Format(locked)), Code::Busy),
            (anyhow::Error::new(ref_publish::PublishError::Format(full)), Code::Output),
            (anyhow::Error::new(missing), Code::Input),
            (io(std::io::Error::from(std::io::ErrorKind::StorageFull)), Code::Output),
            (io(std::io::Error::from_raw_os_error(27)), Code::Output),
            (io(std::io::Error::from(std::io::ErrorKind::NotFound)), Code::Input),
            #[cfg(feature = "train")]
            (
                anyhow::Error::new(ref_train::TrainError::Damaged { path: "s".into(), problem: "checksum".into() }),
                Code::Damaged,
            ),
            (anyhow::anyhow!("scene is empty").context("loading city.glb"), Code::Input),
        ];
        for (e, want) in cases {
            assert_eq!(code(&e), want, "{}", message(&e));
        }
        // A number that merely looks like an errno is not one.
        assert_eq!(code_of_os_text("tile 28 of 30"), None);
        assert_eq!(code_of_os_text("x (os error 28)"), Some(Code::Output));
    }

    #[test]
    fn the_help_table_lists_every_code_once() {
        for c in [Code::Internal, Code::Usage, Code::Input, Code::Damaged, Code::Output, Code::Busy] {
            let n = c as u8;
            assert_eq!(HELP.lines().filter(|l| l.trim_start().starts_with(&format!("{n} "))).count(), 1, "{n}");
        }
    }
}
