//! The `scage` binary: everything it does is in the library (`scage::cli`).

fn main() -> std::process::ExitCode {
    scage::cli::main()
}
