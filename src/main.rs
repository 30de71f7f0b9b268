//! The `flipmhd` command line (`flipmhd::cli`): run, check, compare, study and list plugins.

fn main() -> std::process::ExitCode {
    flipmhd::cli::main()
}
