fn main() -> std::process::ExitCode {
    mpsdf::cli::main()
}
