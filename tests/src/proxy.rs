//! A loopback TCP proxy for chaos tests: sits between workers and the master and, on
//! command, delays every chunk it forwards, cuts connections (both ends closed, FIN)
//! or resets them (RST, by a zero linger). It forwards to a target address that can
//! change (a master restarted on another port). Counts what it did.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::watch;

/// How a connection is ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fault {
    /// Keep forwarding.
    None,
    /// Close both ends.
    Cut,
    /// Reset both ends.
    Reset,
}

/// What the proxy did so far.
#[derive(Debug, Default)]
pub struct ProxyStats {
    /// Connections accepted.
    pub connections: AtomicU64,
    /// Connections cut.
    pub cuts: AtomicU64,
    /// Connections reset.
    pub resets: AtomicU64,
    /// Bytes forwarded, both ways.
    pub bytes: AtomicU64,
}

struct Shared {
    target: Mutex<String>,
    /// Added to every forwarded chunk, in microseconds.
    delay_us: AtomicU64,
    /// Every live connection watches this; a new value ends each with its fault.
    kill: watch::Sender<(u64, Fault)>,
    stats: ProxyStats,
}

/// A running proxy on `127.0.0.1:0`.
pub struct Proxy {
    /// Where workers connect.
    pub addr: String,
    shared: Arc<Shared>,
    accept: tokio::task::JoinHandle<()>,
}

impl Proxy {
    /// Starts forwarding to `target`.
    pub async fn start(target: &str) -> Self {
        let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
        let addr = listener.local_addr().unwrap().to_string();
        let shared = Arc::new(Shared {
            target: Mutex::new(target.to_string()),
            delay_us: AtomicU64::new(0),
            kill: watch::channel((0, Fault::None)).0,
            stats: ProxyStats::default(),
        });
        let s = shared.clone();
        let accept = tokio::spawn(async move {
            while let Ok((client, _)) = listener.accept().await {
                s.stats.connections.fetch_add(1, Ordering::Relaxed);
                tokio::spawn(serve(s.clone(), client));
            }
        });
        Self {
            addr,
            shared,
            accept,
        }
    }

    /// Forwards new connections to `target` from now on.
    pub fn retarget(&self, target: &str) {
        *self.shared.target.lock().unwrap() = target.to_string();
    }

    /// Delays every chunk forwarded from now on by `d`.
    pub fn set_delay(&self, d: Duration) {
        self.shared
            .delay_us
            .store(d.as_micros() as u64, Ordering::Relaxed);
    }

    /// Ends every live connection with `fault`.
    pub fn fault_all(&self, fault: Fault) {
        self.shared.kill.send_modify(|(n, f)| {
            *n += 1;
            *f = fault;
        });
    }

    /// What it did so far.
    pub fn stats(&self) -> &ProxyStats {
        &self.shared.stats
    }
}

impl Drop for Proxy {
    fn drop(&mut self) {
        self.accept.abort();
        self.fault_all(Fault::Cut);
    }
}

async fn serve(s: Arc<Shared>, client: TcpStream) {
    let target = s.target.lock().unwrap().clone();
    let Ok(Ok(upstream)) =
        tokio::time::timeout(Duration::from_secs(5), TcpStream::connect(&target)).await
    else {
        // Nothing to forward to (the master is down): the client sees a closed socket.
        return;
    };
    let _ = client.set_nodelay(true);
    let _ = upstream.set_nodelay(true);
    let mut kill = s.kill.subscribe();
    kill.mark_unchanged();
    let (mut cr, mut cw) = client.into_split();
    let (mut ur, mut uw) = upstream.into_split();
    let up = pump(&s, &mut cr, &mut uw);
    let down = pump(&s, &mut ur, &mut cw);
    let fault = tokio::select! {
        _ = up => Fault::Cut,
        _ = down => Fault::Cut,
        r = kill.changed() => if r.is_ok() { kill.borrow().1 } else { Fault::Cut },
    };
    let (client, upstream) = (
        cr.reunite(cw).expect("same stream"),
        ur.reunite(uw).expect("same stream"),
    );
    match fault {
        Fault::Reset => {
            s.stats.resets.fetch_add(1, Ordering::Relaxed);
            let _ = client.set_zero_linger();
            let _ = upstream.set_zero_linger();
        }
        Fault::Cut | Fault::None => {
            s.stats.cuts.fetch_add(1, Ordering::Relaxed);
        }
    }
    drop((client, upstream));
}

/// Copies `from` to `to`, chunk by chunk, each after the current delay.
async fn pump(
    s: &Shared,
    from: &mut tokio::net::tcp::OwnedReadHalf,
    to: &mut tokio::net::tcp::OwnedWriteHalf,
) {
    let mut buf = vec![0u8; 64 << 10];
    loop {
        let n = match from.read(&mut buf).await {
            Ok(0) | Err(_) => return,
            Ok(n) => n,
        };
        let delay = s.delay_us.load(Ordering::Relaxed);
        if delay > 0 {
            tokio::time::sleep(Duration::from_micros(delay)).await;
        }
        if to.write_all(&buf[..n]).await.is_err() {
            return;
        }
        s.stats.bytes.fetch_add(n as u64, Ordering::Relaxed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    async fn echo_server() -> String {
        let l = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = l.local_addr().unwrap().to_string();
        tokio::spawn(async move {
            while let Ok((mut s, _)) = l.accept().await {
                tokio::spawn(async move {
                    let mut b = [0u8; 1024];
                    while let Ok(n) = s.read(&mut b).await {
                        if n == 0 || s.write_all(&b[..n]).await.is_err() {
                            return;
                        }
                    }
                });
            }
        });
        addr
    }

    #[tokio::test]
    async fn forwards_delays_cuts_and_resets() {
        let p = Proxy::start(&echo_server().await).await;
        let mut c = TcpStream::connect(&p.addr).await.unwrap();
        c.write_all(b"ping").await.unwrap();
        let mut b = [0u8; 4];
        c.read_exact(&mut b).await.unwrap();
        assert_eq!(&b, b"ping");
        // 50 ms each way.
        p.set_delay(Duration::from_millis(50));
        let t = std::time::Instant::now();
        c.write_all(b"pong").await.unwrap();
        c.read_exact(&mut b).await.unwrap();
        assert!(
            t.elapsed() >= Duration::from_millis(100),
            "{:?}",
            t.elapsed()
        );
        p.set_delay(Duration::ZERO);
        p.fault_all(Fault::Cut);
        assert_eq!(c.read(&mut b).await.unwrap(), 0, "a cut is a clean close");
        let mut c = TcpStream::connect(&p.addr).await.unwrap();
        c.write_all(b"x").await.unwrap();
        let mut one = [0u8; 1];
        c.read_exact(&mut one).await.unwrap();
        p.fault_all(Fault::Reset);
        let r = c.read(&mut b).await;
        assert!(
            matches!(&r, Err(e) if e.kind() == std::io::ErrorKind::ConnectionReset),
            "a reset is a reset: {r:?}"
        );
        assert_eq!(p.stats().connections.load(Ordering::Relaxed), 2);
        assert_eq!(p.stats().resets.load(Ordering::Relaxed), 1);
    }
}
