//! The one way the `aviary` commands hear SIGINT and SIGTERM: a cancellation token.

use tokio_util::sync::CancellationToken;

/// Cancels `root` on the first SIGINT or SIGTERM. The handlers are installed before this
/// returns, and stay installed while the future lives: a signal that arrives while the caller
/// is busy elsewhere (between two polls of a loop) is kept, not lost, and one right after
/// start-up is not lost either. Spawn the future; it ends once it has cancelled `root`.
pub fn cancel_on_signal(
    root: CancellationToken,
) -> std::io::Result<impl std::future::Future<Output = ()>> {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        let mut term = signal(SignalKind::terminate())?;
        let mut int = signal(SignalKind::interrupt())?;
        Ok(async move {
            tokio::select! {
                _ = int.recv() => tracing::info!("SIGINT: shutting down"),
                _ = term.recv() => tracing::info!("SIGTERM: shutting down"),
            }
            root.cancel();
        })
    }
    #[cfg(not(unix))]
    {
        let ctrl_c = tokio::signal::ctrl_c();
        Ok(async move {
            let _ = ctrl_c.await;
            root.cancel();
        })
    }
}
