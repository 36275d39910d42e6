//! Diagnostics of every selfplan process: `tracing` to stderr, level from `RUST_LOG` (default
//! `warn`, and `error` for Zenoh, whose warnings are about settings chosen on purpose: gossip off,
//! peers accepted by certificate rather than by name).

/// Installs the subscriber; call once, first thing in `main`.
pub fn init() {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
                tracing_subscriber::EnvFilter::new("warn,zenoh=error,zenoh_link_tls=error")
            }),
        )
        .init();
}
