//! Links by connection string, as rust-mavlink spells them (`serial:PATH:BAUD`, `udpin:ADDR`,
//! `udpout:ADDR`, `tcpin:ADDR`, `tcpout:ADDR`), moving raw bytes with tokio so that the caller
//! sees every frame (for the codec, the signature check and the .tlog).

use std::io;
use std::net::SocketAddr;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream, UdpSocket};
use tokio_serial::SerialPortBuilderExt;

/// A parsed connection string.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Conn {
    /// A serial port and its baud rate.
    Serial(String, u32),
    /// Listen for UDP datagrams; replies go to the last sender.
    UdpIn(SocketAddr),
    /// Send UDP datagrams to an address (and take what comes back).
    UdpOut(SocketAddr),
    /// Accept one TCP client at a time.
    TcpIn(SocketAddr),
    /// Connect to a TCP server.
    TcpOut(SocketAddr),
}

impl std::fmt::Display for Conn {
    /// The connection string, as parsed (a host name as the address it resolved to).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Conn::Serial(path, baud) => write!(f, "serial:{path}:{baud}"),
            Conn::UdpIn(a) => write!(f, "udpin:{a}"),
            Conn::UdpOut(a) => write!(f, "udpout:{a}"),
            Conn::TcpIn(a) => write!(f, "tcpin:{a}"),
            Conn::TcpOut(a) => write!(f, "tcpout:{a}"),
        }
    }
}

impl std::str::FromStr for Conn {
    type Err = String;
    fn from_str(s: &str) -> Result<Conn, String> {
        let (kind, rest) = s.split_once(':').ok_or_else(|| {
            format!("connection {s:?} has no kind (serial:, udpin:, udpout:, tcpin:, tcpout:)")
        })?;
        // An address, or a host name resolved once here (as rust-mavlink does): the first
        // address it has.
        let addr = || match rest.parse::<SocketAddr>() {
            Ok(a) => Ok(a),
            Err(e) => std::net::ToSocketAddrs::to_socket_addrs(rest)
                .ok()
                .and_then(|mut a| a.next())
                .ok_or_else(|| format!("connection {s:?}: {rest:?} is not HOST:PORT ({e})")),
        };
        match kind {
            "serial" => {
                let (path, baud) = rest
                    .rsplit_once(':')
                    .ok_or_else(|| format!("connection {s:?}: serial takes PATH:BAUD"))?;
                let baud = baud
                    .parse()
                    .ok()
                    .filter(|&b: &u32| b > 0)
                    .ok_or_else(|| format!("connection {s:?}: {baud:?} is not a baud rate"))?;
                if path.is_empty() {
                    return Err(format!("connection {s:?}: no serial device path"));
                }
                Ok(Conn::Serial(path.to_string(), baud))
            }
            "udpin" => Ok(Conn::UdpIn(addr()?)),
            "udpout" | "udp" => Ok(Conn::UdpOut(addr()?)),
            "tcpin" => Ok(Conn::TcpIn(addr()?)),
            "tcpout" | "tcp" => Ok(Conn::TcpOut(addr()?)),
            other => Err(format!(
                "connection {s:?}: unknown kind {other:?} (serial, udpin, udpout, tcpin, tcpout)"
            )),
        }
    }
}

/// How long a send may wait for a link to take its bytes. A peer that stops reading (a stuck
/// radio, a ground station that does not read its socket) loses frames rather than stalling the
/// caller's event loop: the board, the failsafes and Ctrl-C carry on.
pub const SEND_TIMEOUT: std::time::Duration = std::time::Duration::from_millis(20);

/// An open link.
#[derive(Debug)]
pub enum Link {
    /// A serial port.
    Serial(tokio_serial::SerialStream),
    /// A UDP socket, the peer replies go to, whether that peer is fixed (`udpout`), and the
    /// sender of the last datagram (`udpin`: it becomes the peer once the caller has found a
    /// good frame in what it sent, see [`Link::confirm_sender`]).
    Udp(UdpSocket, Option<SocketAddr>, bool, Option<SocketAddr>),
    /// A TCP listener and its current client.
    TcpIn(TcpListener, Option<TcpStream>),
    /// A TCP client.
    TcpOut(TcpStream),
}

impl Link {
    /// Opens the link.
    pub async fn open(conn: &Conn) -> io::Result<Link> {
        Ok(match conn {
            Conn::Serial(path, baud) => {
                let port = tokio_serial::new(path, *baud)
                    .timeout(std::time::Duration::from_millis(100))
                    .open_native_async()
                    .map_err(io::Error::other)?;
                Link::Serial(port)
            }
            Conn::UdpIn(a) => Link::Udp(UdpSocket::bind(a).await?, None, false, None),
            Conn::UdpOut(a) => {
                let any: SocketAddr = if a.is_ipv4() {
                    "0.0.0.0:0".parse().map_err(io::Error::other)?
                } else {
                    "[::]:0".parse().map_err(io::Error::other)?
                };
                Link::Udp(UdpSocket::bind(any).await?, Some(*a), true, None)
            }
            Conn::TcpIn(a) => Link::TcpIn(TcpListener::bind(a).await?, None),
            Conn::TcpOut(a) => {
                let s = TcpStream::connect(a).await?;
                s.set_nodelay(true)?;
                Link::TcpOut(s)
            }
        })
    }

    /// Receives some bytes (cancel-safe); `Ok(0)` means the peer closed the stream.
    pub async fn recv(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        match self {
            Link::Serial(p) => p.read(buf).await,
            Link::Udp(s, _, _, sender) => {
                let (n, from) = s.recv_from(buf).await?;
                *sender = Some(from);
                Ok(n)
            }
            Link::TcpIn(l, client) => loop {
                match client {
                    Some(c) => {
                        tokio::select! {
                            r = c.read(buf) => {
                                let n = r?;
                                if n == 0 {
                                    *client = None;
                                    continue;
                                }
                                return Ok(n);
                            }
                            a = l.accept() => {
                                let (s, _) = a?;
                                s.set_nodelay(true)?;
                                *client = Some(s);
                            }
                        }
                    }
                    None => {
                        let (s, _) = l.accept().await?;
                        s.set_nodelay(true)?;
                        *client = Some(s);
                    }
                }
            },
            Link::TcpOut(s) => s.read(buf).await,
        }
    }

    /// On `udpin`, makes the sender of the last datagram the peer replies go to: for the
    /// caller to call once that datagram held a good frame (and a good signature, when frames
    /// are signed), so that a stray datagram cannot take the replies away.
    pub fn confirm_sender(&mut self) {
        if let Link::Udp(_, peer, false, sender @ Some(_)) = self {
            *peer = *sender;
        }
    }

    /// Sends bytes within [`SEND_TIMEOUT`]; on links with no peer yet (udpin before a good
    /// frame came, tcpin with no client) they are dropped. A send that times out may have
    /// written part of a frame, which the peer's parser skips; a tcpin client that does not take
    /// it is dropped (it may connect again).
    pub async fn send(&mut self, bytes: &[u8]) -> io::Result<()> {
        let timed_out = || io::Error::new(io::ErrorKind::TimedOut, "the peer does not read");
        let within = |r: Result<io::Result<()>, tokio::time::error::Elapsed>| {
            r.unwrap_or_else(|_| Err(timed_out()))
        };
        match self {
            Link::Serial(p) => within(tokio::time::timeout(SEND_TIMEOUT, p.write_all(bytes)).await),
            Link::Udp(s, peer, _, _) => match peer {
                Some(a) => s.send_to(bytes, *a).await.map(|_| ()),
                None => Ok(()),
            },
            Link::TcpIn(_, client) => match client {
                Some(c) => {
                    let r = within(tokio::time::timeout(SEND_TIMEOUT, c.write_all(bytes)).await);
                    if r.is_err() {
                        *client = None;
                    }
                    Ok(())
                }
                None => Ok(()),
            },
            Link::TcpOut(s) => within(tokio::time::timeout(SEND_TIMEOUT, s.write_all(bytes)).await),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn connection_strings_parse() {
        assert_eq!(
            "serial:/dev/ttyUSB0:115200".parse::<Conn>(),
            Ok(Conn::Serial("/dev/ttyUSB0".into(), 115200))
        );
        assert_eq!(
            "udpin:0.0.0.0:14550".parse::<Conn>(),
            Ok(Conn::UdpIn("0.0.0.0:14550".parse().expect("addr")))
        );
        assert!(matches!(
            "udpout:127.0.0.1:14550".parse::<Conn>(),
            Ok(Conn::UdpOut(_))
        ));
        assert!(matches!(
            "tcpin:127.0.0.1:5760".parse::<Conn>(),
            Ok(Conn::TcpIn(_))
        ));
        assert!(matches!(
            "tcpout:127.0.0.1:5760".parse::<Conn>(),
            Ok(Conn::TcpOut(_))
        ));
        // A host name, as rust-mavlink takes it.
        match "udpout:localhost:14550".parse::<Conn>() {
            Ok(Conn::UdpOut(a)) => assert!(a.ip().is_loopback() && a.port() == 14550),
            other => panic!("{other:?}"),
        }
        for bad in [
            "",
            "udpin",
            "udpin:nowhere",
            "serial:/dev/ttyS0",
            "serial:/dev/ttyS0:fast",
            "serial:/dev/ttyS0:0",
            "serial::115200",
            "ftp:1.2.3.4:5",
        ] {
            assert!(bad.parse::<Conn>().is_err(), "{bad}");
        }
    }
}
