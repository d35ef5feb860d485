//! Start the HTTP server: telemetry, bind, serve until SIGTERM or SIGINT, then drain.

use tokio::net::TcpListener;

use crate::api::app;
use crate::config::ServeArgs;

/// Blocking entry point of `serve`: builds the runtime and runs until a shutdown signal.
pub fn main(args: ServeArgs) {
    init_tracing();
    let runtime = match tokio::runtime::Builder::new_multi_thread().enable_all().build() {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("cannot start the async runtime: {e}");
            std::process::exit(1);
        }
    };
    if let Err(e) = runtime.block_on(serve(args)) {
        tracing::error!(error = %e, "server failed");
        std::process::exit(1);
    }
}

/// Bind `args.addr` and serve the app until a shutdown signal.
pub async fn serve(args: ServeArgs) -> std::io::Result<()> {
    let listener = TcpListener::bind(args.addr).await?;
    tracing::info!(addr = %listener.local_addr()?, "crusher-cycle listening");
    axum::serve(listener, app(args.limits)).with_graceful_shutdown(shutdown_signal()).await
}

fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt().with_env_filter(filter).try_init();
}

/// Resolves on SIGINT (Ctrl-C) or SIGTERM (Kubernetes' stop signal).
pub async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = terminate => {},
    }
    tracing::info!("shutdown signal received, draining in-flight requests");
}
