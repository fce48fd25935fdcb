//! Progress as every subcommand reports it: in a terminal, a bar (with elapsed time
//! and time left); when stderr is not a terminal (a farm log), one line per finished
//! unit of work (a frame, a study point, a texture) as it finishes; with `--quiet`,
//! nothing (errors still print).

use std::io::IsTerminal;

/// How progress is shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// A bar redrawn in place (stderr is a terminal).
    Bar,
    /// One line per finished unit (stderr is a file or a pipe).
    Lines,
    /// Nothing.
    Quiet,
}

impl Mode {
    /// The mode for this process: `Quiet` with `quiet`, else by whether stderr is a
    /// terminal.
    pub fn detect(quiet: bool) -> Mode {
        if quiet {
            Mode::Quiet
        } else if std::io::stderr().is_terminal() {
            Mode::Bar
        } else {
            Mode::Lines
        }
    }
}

/// A progress report: a bar of `len` steps (shown in `Mode::Bar` only) and lines
/// (printed in `Mode::Lines` only).
pub struct Progress {
    mode: Mode,
    bar: indicatif::ProgressBar,
}

impl Progress {
    /// A report of `len` steps; `template` is indicatif's (`{bar:30}`, `{msg}`,
    /// `{elapsed}`, `{eta}`, `{prefix}` ...).
    pub fn new(mode: Mode, len: u64, template: &str, prefix: String) -> Progress {
        let bar = if mode == Mode::Bar {
            let bar = indicatif::ProgressBar::new(len);
            bar.set_style(
                indicatif::ProgressStyle::with_template(template)
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
                    .progress_chars("=> "),
            );
            bar.set_prefix(prefix);
            bar
        } else {
            indicatif::ProgressBar::hidden()
        };
        Progress { mode, bar }
    }

    /// Moves the bar `n` steps (callable from any thread).
    pub fn inc(&self, n: u64) {
        self.bar.inc(n);
    }

    /// Sets the bar's `{msg}`.
    pub fn message(&self, msg: String) {
        self.bar.set_message(msg);
    }

    /// Prints `text` as one line in `Mode::Lines`.
    pub fn line(&self, text: &str) {
        if self.mode == Mode::Lines {
            eprintln!("{text}");
        }
    }

    /// Removes the bar.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}
