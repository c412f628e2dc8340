fn main() -> anyhow::Result<()> {
    // Let `idrag ... | head` end quietly instead of panicking on a closed pipe.
    #[cfg(unix)]
    // SAFETY: restoring the default SIGPIPE action before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    idrag_cli::main()
}
