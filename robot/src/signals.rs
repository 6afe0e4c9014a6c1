//! The signals that ask a program to stop: Ctrl-C (SIGINT) and, on Unix, SIGTERM, which a
//! service manager (`systemctl stop`) or a `timeout` around a command sends. The robot's runtime
//! and the ground station wait on them beside their work, in a `select!`.

/// Which signal asked the program to stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopSignal {
    /// Ctrl-C (SIGINT).
    Interrupt,
    /// SIGTERM.
    Terminate,
}

impl StopSignal {
    /// The exit status a shell reports for a program this signal ended: 128 + its number.
    pub fn exit_status(self) -> u8 {
        match self {
            StopSignal::Interrupt => 130,
            StopSignal::Terminate => 143,
        }
    }
}

/// Ready at the first Ctrl-C or SIGTERM from the first poll on, with the one that came. A
/// signal no handler can be set up for never comes: the caller goes on rather than stopping at
/// once.
pub async fn stop_requested() -> StopSignal {
    let interrupt = async {
        if tokio::signal::ctrl_c().await.is_err() {
            std::future::pending::<()>().await;
        }
    };
    #[cfg(unix)]
    let terminate = async {
        use tokio::signal::unix::{signal, SignalKind};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                term.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        () = interrupt => StopSignal::Interrupt,
        () = terminate => StopSignal::Terminate,
    }
}
