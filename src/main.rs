fn main() -> std::process::ExitCode {
    // Rust ignores SIGPIPE, so `mpsdf status | head` would panic on the
    // first print after head exits; a command-line tool should just stop.
    #[cfg(unix)]
    // SAFETY: called first thing, before any thread exists; SIG_DFL is a valid handler.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    mpsdf::cli::main()
}
