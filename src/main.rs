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
    // Without a Wayland session (no XDG_RUNTIME_DIR, no WAYLAND_DISPLAY), Mesa's
    // Vulkan driver asks libwayland for a display at every device survey, which
    // prints "error: XDG_RUNTIME_DIR is invalid or not set" each time (four times a
    // training on wgpu). Naming a display that is not there says the same silently.
    if std::env::var_os("XDG_RUNTIME_DIR").is_none()
        && std::env::var_os("WAYLAND_DISPLAY").is_none()
    {
        // SAFETY: before any thread starts, so nothing reads the environment meanwhile.
        unsafe { std::env::set_var("WAYLAND_DISPLAY", NO_WAYLAND_DISPLAY) };
    }
    idrag_cli::main()
}

/// An absolute path where no Wayland display is (libwayland takes an absolute
/// `WAYLAND_DISPLAY` as the socket itself, without the runtime directory).
const NO_WAYLAND_DISPLAY: &str = "/nonexistent/idrag-no-wayland-display";
