//! The signals that ask a program to stop: Ctrl-C (SIGINT) and, on Unix, SIGTERM, which a
//! service manager (`systemctl stop`) or a `timeout` around a command sends, and SIGHUP, which
//! comes when the terminal or the remote session a program was started from goes away. The
//! robot's runtime and the ground station wait on them beside their work, in a `select!`.

/// Which signal asked the program to stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopSignal {
    /// Ctrl-C (SIGINT).
    Interrupt,
    /// SIGTERM.
    Terminate,
    /// SIGHUP: the terminal or remote session closed. By default it would end the program where
    /// it stands, the wheels left at their last command.
    Hangup,
}

impl StopSignal {
    /// Every signal that asks a program to stop.
    pub const ALL: [StopSignal; 3] = [
        StopSignal::Interrupt,
        StopSignal::Terminate,
        StopSignal::Hangup,
    ];
}

impl StopSignal {
    /// The exit status a shell reports for a program this signal ended: 128 + its number.
    pub fn exit_status(self) -> u8 {
        match self {
            StopSignal::Interrupt => 130,
            StopSignal::Terminate => 143,
            StopSignal::Hangup => 129,
        }
    }
}

/// Ready at the first Ctrl-C, SIGTERM or SIGHUP from the first poll on, with the one that came.
/// A signal no handler can be set up for never comes: the caller goes on rather than stopping
/// at once.
pub async fn stop_requested() -> StopSignal {
    let interrupt = async {
        if tokio::signal::ctrl_c().await.is_err() {
            std::future::pending::<()>().await;
        }
    };
    let terminate = unix_signal(Kind::Terminate);
    let hangup = unix_signal(Kind::Hangup);
    tokio::select! {
        () = interrupt => StopSignal::Interrupt,
        () = terminate => StopSignal::Terminate,
        () = hangup => StopSignal::Hangup,
    }
}

/// The Unix signals waited on beside Ctrl-C.
enum Kind {
    Terminate,
    Hangup,
}

/// Ready when the signal `kind` comes; never where no handler can be set up for it (or off
/// Unix).
async fn unix_signal(kind: Kind) {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        let kind = match kind {
            Kind::Terminate => SignalKind::terminate(),
            Kind::Hangup => SignalKind::hangup(),
        };
        if let Ok(mut s) = signal(kind) {
            s.recv().await;
            return;
        }
    }
    #[cfg(not(unix))]
    let _ = kind;
    std::future::pending::<()>().await
}
