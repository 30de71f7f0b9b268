//! The `flipmhd` command line (`run`, `resume`, `check`, `compare`,
//! `study`, `plugins`), as a library so that a crate with plugins of its
//! own offers the same commands from a three-line `main`:
//!
//! ```no_run
//! fn main() -> std::process::ExitCode {
//!     flipmhd::cli::main()
//! }
//! ```
//!
//! Every plugin linked into the binary is available to every command
//! (`examples/plugin_crate/` is such a crate). [`main_with`] takes the
//! program's name and the arguments, for a binary that goes by its own
//! name or for calling the command line from code.

mod args;
mod commands;

use args::{Cli, Command};
use clap::{CommandFactory, FromArgMatches};
use std::ffi::OsString;
use std::process::ExitCode;

/// `println!` for what a command prints: a failed write returns a
/// [`Stdout`] error from the command (every command prints only after its
/// files are written).
macro_rules! out {
    ($($arg:tt)*) => {
        $crate::cli::write_line(format_args!($($arg)*))?
    };
}
use out;

/// Who the command line says it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Program {
    /// The name `--version` prints and recorded command lines (in
    /// `compare` tables and study reports) begin with. Usage lines name
    /// the binary as it was started (its file name).
    pub name: &'static str,
    /// The version `--version` prints.
    pub version: &'static str,
}

impl Program {
    /// `flipmhd` and this library's version.
    pub const FLIPMHD: Program = Program {
        name: "flipmhd",
        version: env!("CARGO_PKG_VERSION"),
    };
}

/// Runs the command line of this process ([`std::env::args_os`]) as
/// [`Program::FLIPMHD`]; see [`main_with`].
pub fn main() -> ExitCode {
    main_with(&Program::FLIPMHD, std::env::args_os())
}

/// Parses `args` (the program's own path first, as in
/// [`std::env::args_os`]), runs the command and returns its exit code:
/// 0 on success, and when standard output was closed (`flipmhd plugins |
/// head -3`), as Unix tools do; 2 for a command line clap rejects (its
/// message and usage on stderr); 75 for a run stopped by `--stop-after`
/// with its checkpoint written; 128 + the signal's number (130, 143) for a
/// run stopped by SIGINT or SIGTERM, as the signal's default would end it;
/// 1 for any other error, after `error: ` and the error with its causes on
/// stderr. `--help` and `--version` print to stdout and return 0.
pub fn main_with<I, T>(program: &Program, args: I) -> ExitCode
where
    I: IntoIterator<Item = T>,
    T: Into<OsString>,
{
    let args: Vec<OsString> = args.into_iter().map(Into::into).collect();
    let cli = match parse(program, &args) {
        Ok(cli) => cli,
        Err(e) => {
            // Help and version are "errors" to clap; a failed print (a
            // closed pipe) changes nothing, as for clap's own exit.
            let _ = e.print();
            return ExitCode::from(u8::try_from(e.exit_code()).unwrap_or(2));
        }
    };
    exit_code(execute(cli, &command_line(program, &args)))
}

/// The derived grammar under the program's name and version.
fn parse(program: &Program, args: &[OsString]) -> Result<Cli, clap::Error> {
    let mut command = Cli::command().name(program.name).version(program.version);
    let mut matches = command.try_get_matches_from_mut(args)?;
    Cli::from_arg_matches_mut(&mut matches).map_err(|e| e.format(&mut command))
}

/// Runs one command.
fn execute(cli: Cli, command_line: &str) -> anyhow::Result<()> {
    match cli.command {
        Command::Run(a) => commands::run(a),
        Command::Resume(a) => commands::resume(a),
        Command::Check(a) => commands::check(a),
        Command::Compare(a) => commands::compare(a, command_line),
        Command::Study(a) => commands::study(a, command_line),
        Command::Plugins(a) => commands::plugins(a),
    }
}

/// A command's outcome as the process's exit code, with its message on
/// stderr (see [`main_with`]).
fn exit_code(outcome: anyhow::Result<()>) -> ExitCode {
    let Err(e) = outcome else {
        return ExitCode::SUCCESS;
    };
    if let Some(Stdout::Closed) = e.downcast_ref::<Stdout>() {
        return ExitCode::SUCCESS;
    }
    let run_error = e.downcast_ref::<crate::run::RunError>();
    if let Some(stop @ crate::run::RunError::Stopped { .. }) = run_error {
        // Not an error: the run stopped where it was asked to.
        eprintln!("{stop}");
        return ExitCode::from(stop.exit_code());
    }
    eprintln!("error: {e:#}");
    match run_error {
        Some(r) => ExitCode::from(r.exit_code()),
        None => ExitCode::FAILURE,
    }
}

/// The command line as typed, quoted where the shell needs it, under the
/// program's name (what `compare` and `study` record).
fn command_line(program: &Program, args: &[OsString]) -> String {
    std::iter::once(program.name.to_string())
        .chain(args.iter().skip(1).map(|a| {
            let a = a.to_string_lossy();
            if a.contains([' ', '{', '"']) {
                format!("'{a}'")
            } else {
                a.into_owned()
            }
        }))
        .collect::<Vec<_>>()
        .join(" ")
}

/// A line that could not be written to standard output.
#[derive(Debug, thiserror::Error)]
enum Stdout {
    /// The reader went away (a closed pipe): the command ends quietly.
    #[error("standard output is closed")]
    Closed,
    /// Any other failure (a full disk under `> file`): an error.
    #[error("cannot write to standard output: {0}")]
    Failed(std::io::Error),
}

/// Writes one line to standard output (what [`out!`] expands to).
fn write_line(line: std::fmt::Arguments) -> Result<(), Stdout> {
    use std::io::Write;
    writeln!(std::io::stdout(), "{line}").map_err(|e| match e.kind() {
        std::io::ErrorKind::BrokenPipe => Stdout::Closed,
        _ => Stdout::Failed(e),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_program_gives_its_own_name_and_version() {
        let program = Program {
            name: "mysim",
            version: "2.1.0",
        };
        let command = Cli::command().name(program.name).version(program.version);
        assert_eq!(command.render_version(), "mysim 2.1.0\n");
        assert_eq!(
            Cli::command().render_version(),
            format!("flipmhd {}\n", env!("CARGO_PKG_VERSION"))
        );
        let args: Vec<OsString> = ["target/mysim", "compare", "a b.json", "--vary", "kernel"]
            .map(OsString::from)
            .into();
        assert_eq!(
            command_line(&program, &args),
            "mysim compare 'a b.json' --vary kernel"
        );
    }

    #[test]
    fn a_rejected_command_line_is_a_usage_error() {
        let args = ["flipmhd", "run"].map(OsString::from);
        let e = parse(&Program::FLIPMHD, &args).err().expect("no scenario");
        assert_eq!(e.kind(), clap::error::ErrorKind::MissingRequiredArgument);
        assert_eq!(e.exit_code(), 2);
    }
}
