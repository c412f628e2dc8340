fn main() -> std::process::ExitCode {
    // Let `idrag ... | head` end quietly instead of panicking on a closed pipe.
    #[cfg(unix)]
    // SAFETY: restoring the default SIGPIPE action before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
        // Past a file-size limit (`ulimit -f`) a write then fails with EFBIG, which is
        // reported naming the file, instead of the signal killing the process silently.
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
    // No Wayland session: name an absent display, so that Mesa's driver does not
    // print an XDG_RUNTIME_DIR error at each device survey.
    if let Some(display) = idrag_cli::absent_wayland_display() {
        // SAFETY: before any thread starts, so nothing reads the environment meanwhile.
        unsafe { std::env::set_var("WAYLAND_DISPLAY", display) };
    }
    idrag_cli::main()
}
