//! The planner's hold on the cell's lease (executor `safety` module docs): a thread that
//! sends this client's heartbeat every [`BEAT_PERIOD`] for as long as the [`Link`](super::Link)
//! lives, and a release when it is dropped. Beating from a thread of its own keeps the lease
//! through long planning (the executor's timeout is 1 s by default; a trial can take longer
//! to plan), while a killed or crashed planner falls silent at once and its motion is stopped.
//!
//! The lease id is random per run (never 0), so two runs of the same program, or a restarted
//! one, are different clients: a new planner cannot keep a dead one's motion alive.
//!
//! Owns: the heartbeat publisher. Not the decision (the executor's).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use iceoryx2::config::Config;
use shared::ipc::{self, IpcError, service};
use shared::msg::{Header, Heartbeat};

/// Time between heartbeats (the executor's default timeout is 10 of them).
pub const BEAT_PERIOD: Duration = Duration::from_millis(100);

/// A fresh lease id: random, non-zero (std's per-process random hash keys, mixed with the pid
/// and the time, so no dependency is needed for 64 random bits).
pub fn new_owner_id() -> u64 {
    use std::hash::{BuildHasher, Hasher};
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u32(std::process::id());
    h.write_u128(std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos()));
    h.finish().max(1)
}

/// The heartbeat thread of one client.
#[derive(Debug)]
pub struct Keepalive {
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
}

impl Keepalive {
    /// Starts beating for `owner` on the cell `namespace` (its own iceoryx2 node,
    /// `<node_name>-lease`). The publisher is made before this returns, so its errors are
    /// the caller's.
    pub fn start(cfg: &Config, namespace: &str, node_name: &str, owner: u64) -> Result<Keepalive, IpcError> {
        let (cfg, namespace, node_name) = (cfg.clone(), namespace.to_string(), format!("{node_name}-lease"));
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, rx) = std::sync::mpsc::channel::<Result<(), IpcError>>();
        let flag = Arc::clone(&stop);
        let handle = std::thread::Builder::new()
            .name("lease".into())
            .spawn(move || {
                // iceoryx2 ports stay on the thread that made them.
                let made = ipc::node(&cfg, &node_name).and_then(|node| {
                    let publisher = ipc::publisher::<Heartbeat>(&node, &namespace, service::HEARTBEAT)?;
                    Ok((node, publisher))
                });
                let (_node, publisher) = match made {
                    Ok(p) => {
                        let _ = tx.send(Ok(()));
                        p
                    }
                    Err(e) => {
                        let _ = tx.send(Err(e));
                        return;
                    }
                };
                let pid = std::process::id();
                let mut seq = 0u64;
                let mut beat = |flags: u32| {
                    seq += 1;
                    let mut b = Heartbeat::new(Header::new(seq, shared::clock::now_ns()), owner, pid);
                    b.flags = flags;
                    let _ = publisher.send_copy(b);
                };
                while !flag.load(Ordering::Acquire) {
                    beat(0);
                    std::thread::park_timeout(BEAT_PERIOD);
                }
                beat(Heartbeat::RELEASE);
            })
            .map_err(|e| IpcError::Other { what: "start the lease thread".into(), detail: e.to_string() })?;
        match rx.recv() {
            Ok(Ok(())) => Ok(Keepalive { stop, handle: Some(handle) }),
            Ok(Err(e)) => {
                let _ = handle.join();
                Err(e)
            }
            Err(_) => Err(IpcError::Other { what: "the lease thread".into(), detail: "ended before it started".into() }),
        }
    }
}

impl Drop for Keepalive {
    /// Gives the lease up (a release heartbeat) and ends the thread.
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(h) = self.handle.take() {
            h.thread().unpark();
            let _ = h.join();
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn lease_ids_are_non_zero_and_differ() {
        let ids: std::collections::HashSet<u64> = (0..1000).map(|_| super::new_owner_id()).collect();
        assert_eq!(ids.len(), 1000);
        assert!(!ids.contains(&0));
    }
}
