//! systemd's readiness protocol (`sd_notify`), by hand: one datagram per message to the
//! socket named in `$NOTIFY_SOCKET` (a path, or `@name` for an abstract socket).
//!
//! Owns the wire format and the watchdog interval. It must not decide *when* to say
//! what: the daemons call [`Notifier::send`] after binding or registering, around a
//! reload and on the way out, and [`Notifier::watchdog_interval`] tells them how often to
//! ping. Without `$NOTIFY_SOCKET` (not run by systemd) every call is a no-op.

use std::io;
use std::os::unix::net::UnixDatagram;
use std::path::PathBuf;
use std::time::Duration;

/// One thing to tell the service manager.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Notice {
    /// `READY=1`: start-up finished (the master bound its socket, the worker registered).
    Ready,
    /// `RELOADING=1`: re-reading the configuration; `Ready` follows.
    Reloading,
    /// `STOPPING=1`: shutting down (a worker drains first).
    Stopping,
    /// `WATCHDOG=1`: still alive.
    Watchdog,
    /// `STATUS=…`: one line for `systemctl status`.
    Status(String),
}

impl Notice {
    fn line(&self) -> String {
        match self {
            Notice::Ready => "READY=1".into(),
            Notice::Reloading => "RELOADING=1".into(),
            Notice::Stopping => "STOPPING=1".into(),
            Notice::Watchdog => "WATCHDOG=1".into(),
            // One line: a newline would start another assignment.
            Notice::Status(s) => format!("STATUS={}", s.replace('\n', " ")),
        }
    }
}

/// Where notices go. Cheap to clone; sends are synchronous and never block for long
/// (a datagram to a local socket).
#[derive(Clone, Debug, Default)]
pub struct Notifier {
    /// `None`: not under systemd, every send is a no-op.
    socket: Option<String>,
    /// `$WATCHDOG_USEC`, when the watchdog is on and meant for this process.
    watchdog: Option<Duration>,
}

impl Notifier {
    /// From the environment: `$NOTIFY_SOCKET`, and `$WATCHDOG_USEC` unless
    /// `$WATCHDOG_PID` names another process.
    pub fn from_env() -> Self {
        let var = |k: &str| std::env::var(k).ok().filter(|v| !v.is_empty());
        let for_us =
            var("WATCHDOG_PID").is_none_or(|p| p.parse::<u32>().ok() == Some(std::process::id()));
        Self {
            socket: var("NOTIFY_SOCKET"),
            watchdog: var("WATCHDOG_USEC")
                .filter(|_| for_us)
                .and_then(|u| u.parse::<u64>().ok())
                .filter(|&u| u > 0)
                .map(Duration::from_micros),
        }
    }

    /// Sends to `socket` (a path, or `@name`), with the watchdog at `watchdog` if any.
    pub fn to_socket(socket: impl Into<String>, watchdog: Option<Duration>) -> Self {
        Self {
            socket: Some(socket.into()),
            watchdog,
        }
    }

    /// Whether a service manager is listening.
    pub fn enabled(&self) -> bool {
        self.socket.is_some()
    }

    /// How often to send [`Notice::Watchdog`]: half the manager's timeout, as
    /// `sd_watchdog_enabled(3)` advises; `None` when the watchdog is off.
    pub fn watchdog_interval(&self) -> Option<Duration> {
        self.watchdog.map(|w| w / 2)
    }

    /// Sends `notices` in one datagram. Errors are for the caller to log: a lost
    /// notice must not stop a daemon.
    pub fn send(&self, notices: &[Notice]) -> io::Result<()> {
        let Some(socket) = &self.socket else {
            return Ok(());
        };
        let mut msg = String::new();
        for n in notices {
            msg.push_str(&n.line());
            msg.push('\n');
        }
        let sock = UnixDatagram::unbound()?;
        match socket.strip_prefix('@') {
            Some(name) => send_abstract(&sock, name, msg.as_bytes()),
            None => sock
                .send_to(msg.as_bytes(), PathBuf::from(socket))
                .map(drop),
        }
    }

    /// [`Notifier::send`], logging a failure instead of returning it.
    pub fn tell(&self, notices: &[Notice]) {
        if let Err(e) = self.send(notices) {
            tracing::warn!(socket = ?self.socket, "sd_notify: {e}");
        }
    }
}

#[cfg(target_os = "linux")]
fn send_abstract(sock: &UnixDatagram, name: &str, msg: &[u8]) -> io::Result<()> {
    use std::os::linux::net::SocketAddrExt;
    let addr = std::os::unix::net::SocketAddr::from_abstract_name(name.as_bytes())?;
    sock.send_to_addr(msg, &addr).map(drop)
}

#[cfg(not(target_os = "linux"))]
fn send_abstract(_: &UnixDatagram, name: &str, _: &[u8]) -> io::Result<()> {
    Err(io::Error::new(
        io::ErrorKind::Unsupported,
        format!("abstract socket @{name} outside Linux"),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn listen() -> (tempfile::TempDir, UnixDatagram, String) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("notify.sock");
        let sock = UnixDatagram::bind(&path).unwrap();
        sock.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        (dir, sock, path.to_str().unwrap().to_string())
    }

    fn recv(sock: &UnixDatagram) -> String {
        let mut buf = [0u8; 512];
        let n = sock.recv(&mut buf).unwrap();
        String::from_utf8(buf[..n].to_vec()).unwrap()
    }

    #[test]
    fn each_notice_arrives_as_the_protocol_line_systemd_expects() {
        let (_dir, sock, path) = listen();
        let n = Notifier::to_socket(path, None);
        for (notice, line) in [
            (Notice::Ready, "READY=1\n"),
            (Notice::Reloading, "RELOADING=1\n"),
            (Notice::Stopping, "STOPPING=1\n"),
            (Notice::Watchdog, "WATCHDOG=1\n"),
        ] {
            n.send(std::slice::from_ref(&notice)).unwrap();
            assert_eq!(recv(&sock), line, "{notice:?}");
        }
    }

    #[test]
    fn several_notices_share_one_datagram_and_a_status_stays_on_one_line() {
        let (_dir, sock, path) = listen();
        Notifier::to_socket(path, None)
            .send(&[Notice::Ready, Notice::Status("registered\nas w3".into())])
            .unwrap();
        assert_eq!(recv(&sock), "READY=1\nSTATUS=registered as w3\n");
    }

    #[test]
    fn the_watchdog_is_pinged_at_half_its_timeout_and_not_at_all_when_off() {
        let n = Notifier::to_socket("/nonexistent", Some(Duration::from_secs(30)));
        assert_eq!(n.watchdog_interval(), Some(Duration::from_secs(15)));
        assert_eq!(Notifier::default().watchdog_interval(), None);
    }

    #[test]
    fn without_a_socket_sending_does_nothing_and_a_dead_socket_is_an_error() {
        let off = Notifier::default();
        assert!(!off.enabled());
        off.send(&[Notice::Ready]).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let gone = dir.path().join("gone.sock");
        let err = Notifier::to_socket(gone.to_str().unwrap(), None)
            .send(&[Notice::Ready])
            .unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::NotFound, "{err}");
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn an_abstract_socket_is_reached_by_its_at_name() {
        use std::os::linux::net::SocketAddrExt;
        let name = format!("rayfarm-notify-test-{}", std::process::id());
        let addr = std::os::unix::net::SocketAddr::from_abstract_name(name.as_bytes()).unwrap();
        let sock = UnixDatagram::bind_addr(&addr).unwrap();
        sock.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        Notifier::to_socket(format!("@{name}"), None)
            .send(&[Notice::Stopping])
            .unwrap();
        assert_eq!(recv(&sock), "STOPPING=1\n");
    }
}
