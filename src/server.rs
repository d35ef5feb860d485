//! Start the HTTP server: telemetry, bind, serve until SIGTERM or SIGINT, then drain.

use std::future::Future;
use std::time::Duration;

use axum::Router;
use tokio::net::TcpListener;

use crate::api::app;
use crate::config::ServeArgs;
use crate::telemetry;

/// Blocking entry point of `serve`: builds the runtime and runs until a shutdown signal.
pub fn main(args: ServeArgs) {
    telemetry::init(args.log_format);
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

/// Bind `args.addr` and serve the app until SIGTERM or SIGINT.
pub async fn serve(args: ServeArgs) -> std::io::Result<()> {
    let listener = TcpListener::bind(args.addr).await?;
    tracing::info!(addr = %listener.local_addr()?, limits = ?args.limits, cors = ?args.app_config().cors, "crusher-cycle listening");
    serve_with(listener, app(args.app_config()), shutdown_signal(), args.drain_timeout()).await
}

/// Serve `router` on `listener` until `shutdown` resolves; then stop accepting, let in-flight
/// requests finish, and return — after at most `drain_timeout` even if some are still running.
/// Tests use it with a listener on port 0 and their own trigger.
pub async fn serve_with(
    listener: TcpListener,
    router: Router,
    shutdown: impl Future<Output = ()> + Send + 'static,
    drain_timeout: Duration,
) -> std::io::Result<()> {
    let (started_tx, started_rx) = tokio::sync::oneshot::channel::<()>();
    let signal = async move {
        shutdown.await;
        tracing::info!(drain_timeout_s = drain_timeout.as_secs_f64(), "shutting down: draining in-flight requests");
        let _ = started_tx.send(());
    };
    let server = std::future::IntoFuture::into_future(axum::serve(listener, router).with_graceful_shutdown(signal));
    let deadline = async move {
        if started_rx.await.is_ok() {
            tokio::time::sleep(drain_timeout).await;
        } else {
            std::future::pending::<()>().await;
        }
    };
    tokio::select! {
        result = server => {
            tracing::info!("all requests finished, bye");
            result
        }
        () = deadline => {
            tracing::warn!("drain timeout reached with requests still in flight; exiting anyway");
            Ok(())
        }
    }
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
}
