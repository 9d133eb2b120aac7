//! A scripted UAV daemon on a loopback socket, for coordinator tests that need a member but no
//! vehicle: it sends its State (holding at one point), an "in control" Heartbeat and the id of
//! the mission it holds (MISSION_CURRENT) every 100 ms, and records the commands it is sent.

use aviary::geom::Vec3;
use aviary::mission::wire::{MissionIn, Target};
use aviary::swarm::{Identity, SwarmCodec, SwarmMsg};
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::net::UdpSocket;

/// A running fake daemon; dropped, its task ends.
pub struct FakeDaemon {
    /// The MAV_CMD of each command heard.
    pub commands: Arc<Mutex<Vec<u16>>>,
    task: tokio::task::JoinHandle<()>,
}

impl FakeDaemon {
    /// Binds the daemon's socket on loopback (the fleet's `swarm_addr` for it is the address
    /// returned); nothing is sent until [`FakeDaemon::fly`].
    pub async fn bind() -> (UdpSocket, SocketAddr) {
        let sock = UdpSocket::bind("127.0.0.1:0").await.unwrap();
        let addr = sock.local_addr().unwrap();
        (sock, addr)
    }

    /// UAV `id` at `pos`, holding `mission_id`, reporting to the coordinator at `coord`.
    pub fn fly(sock: UdpSocket, id: u8, pos: Vec3, mission_id: u32, coord: SocketAddr) -> Self {
        let commands = Arc::new(Mutex::new(Vec::new()));
        let heard = Arc::clone(&commands);
        let task = tokio::spawn(async move {
            let mut codec = SwarmCodec::new(Identity::uav(id), None);
            let mut every = tokio::time::interval(Duration::from_millis(100));
            let mut buf = vec![0u8; 65_536];
            let to_coord = Target {
                system: 0,
                component: 0,
            };
            loop {
                tokio::select! {
                    _ = every.tick() => {
                        for m in [
                            SwarmMsg::State { uav_id: id, time_boot_ms: 0, pos_enu_m: pos, vel_enu_mps: Vec3::zeros() },
                            SwarmMsg::Heartbeat { system_id: id, active: true, holding: false },
                            SwarmMsg::Mission {
                                from_system_id: id,
                                to: to_coord,
                                msg: MissionIn::Current { seq: 0, total: 0, mission_id },
                            },
                        ] {
                            let _ = sock.send_to(&codec.encode(&m), coord).await;
                        }
                    }
                    r = sock.recv_from(&mut buf) => {
                        let Ok((n, _)) = r else { return };
                        for a in codec.decode(&buf[..n]).accepted {
                            if let SwarmMsg::Command { command, .. } = a.msg {
                                heard.lock().unwrap().push(command);
                            }
                        }
                    }
                }
            }
        });
        FakeDaemon { commands, task }
    }
}

impl Drop for FakeDaemon {
    fn drop(&mut self) {
        self.task.abort();
    }
}
