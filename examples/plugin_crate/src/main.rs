//! `flipmhd` with one more problem, `acoustic_wave`, from this crate: the
//! whole command line comes from the library, and the plugin is linked
//! because it is a module of this binary.

mod acoustic_wave;

fn main() -> std::process::ExitCode {
    flipmhd::cli::main()
}
