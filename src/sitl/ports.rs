//! Free loopback UDP ports for the processes and sockets of a SITL run ([`PortProbes`]), picked
//! where no port-0 bind on the machine can take them before their owner binds them.

use std::net::{SocketAddr, UdpSocket};

/// `n` distinct free UDP ports on 127.0.0.1, each held by a bound probe socket until the
/// process that will own it is about to start ([`PortProbes::release`]).
///
/// The ports come from below the kernel's ephemeral range (`ip_local_port_range`) where it
/// leaves room: a port handed from a released probe to a child that binds it a moment later
/// could otherwise be taken in between by anything on the machine binding port 0 (parallel
/// tests do, by the hundred), and the child then failed to start (a `uav 3 exited early`
/// seen once in a test run). Below that range only a program choosing the same fixed port in
/// the same few milliseconds can take it.
pub struct PortProbes {
    held: Vec<(SocketAddr, Option<UdpSocket>)>,
}

impl PortProbes {
    /// Binds `n` probes (see the type).
    pub fn bind(n: usize) -> std::io::Result<PortProbes> {
        let low = std::fs::read_to_string("/proc/sys/net/ipv4/ip_local_port_range")
            .ok()
            .and_then(|t| t.split_whitespace().next()?.parse::<u16>().ok())
            .unwrap_or(32768);
        const FIXED_FROM: u16 = 20000;
        let mut held = Vec::with_capacity(n);
        if low > FIXED_FROM + 2048 {
            // Start at a random port, then walk on: a taken port is skipped.
            let span = low - FIXED_FROM;
            let mut port = FIXED_FROM + rand::random_range(0..span);
            for _ in 0..span {
                if held.len() == n {
                    break;
                }
                if let Ok(s) = UdpSocket::bind(("127.0.0.1", port)) {
                    held.push((s.local_addr()?, Some(s)));
                }
                port = if port + 1 >= low {
                    FIXED_FROM
                } else {
                    port + 1
                };
            }
        }
        // A machine with no room below its ephemeral range: the kernel's choice.
        while held.len() < n {
            let s = UdpSocket::bind("127.0.0.1:0")?;
            held.push((s.local_addr()?, Some(s)));
        }
        Ok(PortProbes { held })
    }

    /// The probes' addresses, in the order bound.
    pub fn addrs(&self) -> Vec<SocketAddr> {
        self.held.iter().map(|(a, _)| *a).collect()
    }

    /// Frees `addr` for the process about to bind it.
    pub fn release(&mut self, addr: SocketAddr) {
        if let Some((_, s)) = self.held.iter_mut().find(|(a, _)| *a == addr) {
            s.take();
        }
    }
}
