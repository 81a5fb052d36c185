//! The `icetank` command: everything is in the library, shared with the Python package.

fn main() -> std::process::ExitCode {
    std::process::ExitCode::from(icetank::main(std::env::args_os()))
}
