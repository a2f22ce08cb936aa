//! The budget of sockets that have not yet proved a key: a few per address and a few
//! in total, apart from the caps of authenticated connections ([`crate::server`]'s
//! `Slot`), so that idle or trickling sockets cannot lock out a peer with a key.
//!
//! A socket over the budget takes the place of the oldest one (of its own address when
//! that address holds its share, else of anyone): an idle socket is the oldest sooner or
//! later, while an honest handshake takes a round trip. Pure bookkeeping: no sockets,
//! no clocks; the evicted socket's task learns it when its [`Evicted`] resolves.

use std::collections::{BTreeMap, HashMap};
use std::net::IpAddr;

use tokio::sync::oneshot;

/// The address a socket from `ip` counts under: itself for IPv4 (and IPv4 mapped into
/// IPv6), its /64 for IPv6, where one host may hold every address of its network.
pub(crate) fn network(ip: IpAddr) -> IpAddr {
    match ip {
        IpAddr::V4(_) => ip,
        IpAddr::V6(v6) => match v6.to_ipv4_mapped() {
            Some(v4) => IpAddr::V4(v4),
            None => {
                let s = v6.segments();
                IpAddr::from([s[0], s[1], s[2], s[3], 0, 0, 0, 0])
            }
        },
    }
}

/// Resolves (with an error) when the socket's place was given to a newer one.
pub(crate) type Evicted = oneshot::Receiver<()>;

/// The sockets in handshake, oldest first.
#[derive(Debug)]
pub(crate) struct Pending {
    /// Most sockets in handshake from one address.
    per_addr: usize,
    /// Most sockets in handshake in all.
    total: usize,
    /// The next ticket: tickets grow, so the smallest is the oldest socket.
    next: u64,
    /// Each socket's address, and the sender whose drop evicts it.
    sockets: BTreeMap<u64, (IpAddr, oneshot::Sender<()>)>,
    /// Sockets per address (no zero entries).
    by_addr: HashMap<IpAddr, usize>,
}

impl Pending {
    /// An empty budget of `per_addr` sockets per address and `total` in all (each at
    /// least 1).
    pub(crate) fn new(per_addr: usize, total: usize) -> Self {
        Self {
            per_addr: per_addr.max(1),
            total: total.max(1),
            next: 0,
            sockets: BTreeMap::new(),
            by_addr: HashMap::new(),
        }
    }

    /// Gives a socket from `ip` a place, evicting the oldest where the budget is full;
    /// returns its ticket (for [`Pending::leave`]), its eviction notice, and the address
    /// of the socket evicted for it, if any.
    pub(crate) fn enter(&mut self, ip: IpAddr) -> (u64, Evicted, Option<IpAddr>) {
        let here = self.by_addr.get(&ip).copied().unwrap_or(0);
        let oldest = if here >= self.per_addr {
            self.sockets
                .iter()
                .find(|(_, (a, _))| *a == ip)
                .map(|(&t, _)| t)
        } else if self.sockets.len() >= self.total {
            self.sockets.keys().next().copied()
        } else {
            None
        };
        let evicted = oldest.and_then(|t| self.remove(t));
        let (tx, rx) = oneshot::channel();
        let ticket = self.next;
        self.next += 1;
        self.sockets.insert(ticket, (ip, tx));
        *self.by_addr.entry(ip).or_insert(0) += 1;
        (ticket, rx, evicted)
    }

    /// The socket of `ticket` authenticated or closed: its place is free (nothing
    /// happens when it was evicted already).
    pub(crate) fn leave(&mut self, ticket: u64) {
        self.remove(ticket);
    }

    /// Sockets in handshake now.
    #[cfg(test)]
    pub(crate) fn len(&self) -> usize {
        self.sockets.len()
    }

    fn remove(&mut self, ticket: u64) -> Option<IpAddr> {
        let (ip, _evict) = self.sockets.remove(&ticket)?;
        if let Some(n) = self.by_addr.get_mut(&ip) {
            *n -= 1;
            if *n == 0 {
                self.by_addr.remove(&ip);
            }
        }
        Some(ip)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_ipv6_network_counts_as_one_address() {
        let a: IpAddr = "2001:db8:1:2:aaaa::1".parse().unwrap();
        let b: IpAddr = "2001:db8:1:2:bbbb::7".parse().unwrap();
        let c: IpAddr = "2001:db8:1:3::1".parse().unwrap();
        assert_eq!(network(a), network(b));
        assert_ne!(network(a), network(c));
        let mapped: IpAddr = "::ffff:10.0.0.9".parse().unwrap();
        assert_eq!(network(mapped), ip(9));
        let mut p = Pending::new(1, 8);
        let (_, first, _) = p.enter(network(a));
        let (_, _, gone) = p.enter(network(b));
        assert_eq!(gone, Some(network(a)), "b took a's place: the same /64");
        drop(first);
    }

    fn ip(last: u8) -> IpAddr {
        IpAddr::from([10, 0, 0, last])
    }

    #[test]
    fn a_full_address_gives_its_own_oldest_place_and_no_one_elses() {
        let mut p = Pending::new(2, 10);
        let (_, mut other, _) = p.enter(ip(2));
        let (_, mut first, _) = p.enter(ip(1));
        let (_, mut second, _) = p.enter(ip(1));
        let (_, mut third, evicted) = p.enter(ip(1));
        assert_eq!(evicted, Some(ip(1)));
        assert!(matches!(
            first.try_recv(),
            Err(oneshot::error::TryRecvError::Closed)
        ));
        for kept in [&mut other, &mut second, &mut third] {
            assert!(matches!(
                kept.try_recv(),
                Err(oneshot::error::TryRecvError::Empty)
            ));
        }
        assert_eq!(p.len(), 3);
    }

    #[test]
    fn a_full_budget_gives_the_oldest_place_of_all() {
        let mut p = Pending::new(4, 3);
        let (_, mut a, _) = p.enter(ip(1));
        p.enter(ip(2));
        p.enter(ip(3));
        let (_, _, evicted) = p.enter(ip(4));
        assert_eq!(evicted, Some(ip(1)));
        assert!(a.try_recv().is_err());
        assert_eq!(p.len(), 3);
    }

    #[test]
    fn leaving_frees_the_place_once() {
        let mut p = Pending::new(1, 2);
        let (t, _, _) = p.enter(ip(1));
        p.leave(t);
        p.leave(t);
        assert_eq!(p.len(), 0);
        let (_, _, evicted) = p.enter(ip(1));
        assert_eq!(evicted, None, "the place was free");
        // An evicted socket leaving later frees nothing of its successor's.
        let (t2, _, _) = p.enter(ip(1));
        p.leave(t);
        assert_eq!(p.len(), 1);
        p.leave(t2);
        assert_eq!(p.len(), 0);
    }
}
