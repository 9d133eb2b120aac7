//! A file written by a thread of its own: the .tlogs, a daemon's goal record and a process's log
//! lines. Writers append whole records to the next batch under a lock and never wait on the
//! disk; the writer thread takes the batch whole and writes it.
//!
//! Why: a write(2) to a file can sleep for up to 200 ms when the machine has more dirty pages
//! than its writeback keeps up with (the kernel pauses every task that dirties pages), and a
//! write to a pipe sleeps while its reader is slow. On the thread that runs the control loops
//! of a host's daemons, such a sleep is a missed deadline for each of them: at 249 UAVs, whose
//! .tlogs take 66 MB/s, every daemon of a host lost 250 ms of swarm inputs at once about 25 s
//! into a flight, and held. Through a spool a stalled disk costs a batch that waits longer.
//!
//! Bounded: at most [`SpoolOptions::queue_bytes`] wait for the writer; records beyond are lost,
//! counted and warned about once (the writer is behind). A size cap stops the file at its last
//! whole record below it, with one warning. A write error ends the writing, logged once; what is
//! appended after it is dropped.

use std::io::Write;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::Duration;

/// How a spool writes.
#[derive(Debug, Clone, Copy)]
pub struct SpoolOptions {
    /// What it holds, for its warnings ("tlog", "goals csv", "log").
    pub what: &'static str,
    /// Bytes the file may reach: the first record that would take it beyond stops the
    /// recording, with one warning. `u64::MAX`: no cap.
    pub cap_bytes: u64,
    /// Bytes waiting for the writer at most: records beyond are lost and counted.
    pub queue_bytes: usize,
    /// How long the writer gathers records after each write before the next one: a busy
    /// recording costs a write per period, not one per record. `None`: it writes as soon as
    /// there is something (log lines).
    pub gather: Option<Duration>,
}

/// The appending end. Cheap to clone; when the last clone goes, the writer writes what is left
/// and ends.
#[derive(Debug, Clone)]
pub struct Spool {
    shared: Arc<Shared>,
    /// Held by every clone: its drop closes the spool.
    _alive: Arc<Alive>,
}

/// The writing end: [`SpoolWriter::run`] on a thread that may block.
#[derive(Debug)]
pub struct SpoolWriter {
    shared: Arc<Shared>,
}

#[derive(Debug)]
struct Shared {
    opts: SpoolOptions,
    /// Where the warnings say the records go (a path, "stderr").
    dest: String,
    batch: Mutex<Batch>,
    /// Wakes the writer when a record comes while it waits for one, a sync waits, or the last
    /// clone goes.
    wake: Condvar,
    /// Wakes [`Spool::sync`] after each write.
    written: Condvar,
    /// Set once the cap is reached or a write failed: records are not even gathered any more.
    stopped: AtomicBool,
    /// Records lost because the writer was behind.
    lost: AtomicU64,
}

/// The records gathered for the writer's next write.
#[derive(Debug, Default)]
struct Batch {
    bytes: Vec<u8>,
    records: u64,
    /// Records appended so far, and written so far (for [`Spool::sync`]).
    appended: u64,
    done: u64,
    /// Bytes kept so far, written or waiting (for the cap).
    kept_bytes: u64,
    /// The last clone is gone.
    closed: bool,
    /// A [`Spool::sync`] waits: the writer cuts its gathering short.
    hurry: bool,
    /// The writer waits for a record (not while it gathers or writes): only then does an
    /// append wake it, so a busy recording costs no wake-up per batch.
    idle: bool,
    /// The writer has ended.
    finished: bool,
}

#[derive(Debug)]
struct Alive(Arc<Shared>);

impl Drop for Alive {
    fn drop(&mut self) {
        self.0.lock().closed = true;
        self.0.wake.notify_one();
    }
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Batch> {
        self.batch.lock().unwrap_or_else(|p| p.into_inner())
    }
}

impl Spool {
    /// A spool whose records `dest` names in its warnings, and its writer.
    pub fn new(opts: SpoolOptions, dest: impl Into<String>) -> (Spool, SpoolWriter) {
        let shared = Arc::new(Shared {
            opts,
            dest: dest.into(),
            batch: Mutex::new(Batch::default()),
            wake: Condvar::new(),
            written: Condvar::new(),
            stopped: AtomicBool::new(false),
            lost: AtomicU64::new(0),
        });
        let spool = Spool {
            shared: Arc::clone(&shared),
            _alive: Arc::new(Alive(Arc::clone(&shared))),
        };
        (spool, SpoolWriter { shared })
    }

    /// Appends the record `build` writes into the buffer it is given (it only appends). Returns
    /// whether it was kept: not once the spool stopped (cap, write error), nor when the writer
    /// is [`SpoolOptions::queue_bytes`] behind (counted as lost).
    pub fn append(&self, build: impl FnOnce(&mut Vec<u8>)) -> bool {
        let shared = &*self.shared;
        if shared.stopped.load(Ordering::Relaxed) {
            return false;
        }
        let mut b = shared.lock();
        let start = b.bytes.len();
        build(&mut b.bytes);
        let len = (b.bytes.len() - start) as u64;
        if start + len as usize > shared.opts.queue_bytes {
            b.bytes.truncate(start);
            drop(b);
            if shared.lost.fetch_add(1, Ordering::Relaxed) == 0 {
                tracing::warn!(dest = %shared.dest, "{} writer behind: records lost (counted at the end)",
                    shared.opts.what);
            }
            return false;
        }
        if b.kept_bytes.saturating_add(len) > shared.opts.cap_bytes {
            b.bytes.truncate(start);
            let records = b.appended;
            drop(b);
            if !shared.stopped.swap(true, Ordering::Relaxed) {
                tracing::warn!(dest = %shared.dest, cap_bytes = shared.opts.cap_bytes, records,
                    "{} reached its size cap: recording stopped", shared.opts.what);
            }
            return false;
        }
        b.kept_bytes += len;
        b.appended += 1;
        b.records += 1;
        let wake = b.idle;
        b.idle = false;
        drop(b);
        if wake {
            // Only a writer waiting for a record is woken: one wake-up per batch at most.
            shared.wake.notify_one();
        }
        true
    }

    /// Records lost so far because the writer was behind.
    pub fn lost(&self) -> u64 {
        self.shared.lost.load(Ordering::Relaxed)
    }

    /// Whether it stopped (its cap reached, or a write failed): nothing more is kept.
    pub fn stopped(&self) -> bool {
        self.shared.stopped.load(Ordering::Relaxed)
    }

    /// Waits until everything appended before the call is written (or the writer has ended, or
    /// `timeout` passed): before a process exits, or prints past its log. True when it was.
    pub fn sync(&self, timeout: Duration) -> bool {
        let shared = &*self.shared;
        let mut b = shared.lock();
        let target = b.appended;
        if b.done < target {
            b.hurry = true;
            shared.wake.notify_one();
        }
        let deadline = std::time::Instant::now() + timeout;
        // (Past its cap the spool still writes what it kept: wait for that too.)
        while b.done < target && !b.finished {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                return false;
            }
            b = shared
                .written
                .wait_timeout(b, left)
                .unwrap_or_else(|p| p.into_inner())
                .0;
        }
        b.done >= target
    }
}

impl SpoolWriter {
    /// Writes every batch to `w` until the last [`Spool`] clone is gone; returns the records
    /// written. A write error is logged, stops the spool and is returned.
    pub fn run(self, mut w: impl Write) -> std::io::Result<u64> {
        let shared = &*self.shared;
        let result = (|| {
            let mut written = 0u64;
            let mut spare = Vec::new();
            loop {
                // Wait for a record (or the end), then take the whole batch.
                let mut b = shared.lock();
                while b.records == 0 && !b.closed {
                    b.idle = true;
                    b = shared.wake.wait(b).unwrap_or_else(|p| p.into_inner());
                }
                b.idle = false;
                let closed = b.closed;
                b.hurry = false;
                let records = std::mem::take(&mut b.records);
                let upto = b.appended;
                std::mem::swap(&mut b.bytes, &mut spare);
                drop(b);
                if !spare.is_empty() {
                    w.write_all(&spare).and_then(|()| w.flush())?;
                    written += records;
                }
                spare.clear();
                shared.lock().done = upto;
                shared.written.notify_all();
                if closed {
                    return Ok(written);
                }
                if let Some(period) = shared.opts.gather {
                    // Gather, unless the spool closes or someone waits for what it holds.
                    let b = shared.lock();
                    drop(
                        shared
                            .wake
                            .wait_timeout_while(b, period, |b| !b.closed && !b.hurry)
                            .unwrap_or_else(|p| p.into_inner()),
                    );
                }
            }
        })();
        if let Err(e) = &result {
            shared.stopped.store(true, Ordering::Relaxed);
            tracing::error!(dest = %shared.dest, error = %e, "{} write failed: no more records",
                shared.opts.what);
        }
        let lost = shared.lost.load(Ordering::Relaxed);
        if lost > 0 {
            tracing::warn!(dest = %shared.dest, lost, "{} records lost (writer behind)", shared.opts.what);
        }
        shared.lock().finished = true;
        shared.written.notify_all();
        result
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn opts(cap_bytes: u64, queue_bytes: usize) -> SpoolOptions {
        SpoolOptions {
            what: "test",
            cap_bytes,
            queue_bytes,
            gather: None,
        }
    }

    /// Whether a [`Gate`] lets writes through, and its wake-up.
    type Switch = Arc<(Mutex<bool>, Condvar)>;

    /// A writer that holds every write until the test lets it go.
    #[derive(Clone)]
    struct Gate {
        out: Arc<Mutex<Vec<u8>>>,
        open: Switch,
    }

    impl Gate {
        /// A writer, open or held, with what it wrote and its switch.
        fn new(open: bool) -> (Gate, Arc<Mutex<Vec<u8>>>, Switch) {
            let out = Arc::new(Mutex::new(Vec::new()));
            let switch = Arc::new((Mutex::new(open), Condvar::new()));
            let gate = Gate {
                out: Arc::clone(&out),
                open: Arc::clone(&switch),
            };
            (gate, out, switch)
        }

        fn open(switch: &(Mutex<bool>, Condvar)) {
            *switch.0.lock().unwrap() = true;
            switch.1.notify_all();
        }
    }

    impl Write for Gate {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            let (m, c) = &*self.open;
            let mut g = m.lock().unwrap();
            while !*g {
                g = c.wait(g).unwrap();
            }
            self.out.lock().unwrap().extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn records_arrive_whole_in_order_and_sync_waits_for_them() {
        let (spool, writer) = Spool::new(opts(u64::MAX, 1 << 20), "mem");
        let (sink, out, _) = Gate::new(true);
        let t = std::thread::spawn(move || writer.run(sink));
        let copy = spool.clone();
        for i in 0..1000u32 {
            let s = if i % 2 == 0 { &spool } else { &copy };
            assert!(s.append(|b| b.extend_from_slice(format!("{i};").as_bytes())));
        }
        assert!(spool.sync(Duration::from_secs(10)));
        let expect: String = (0..1000).map(|i| format!("{i};")).collect();
        assert_eq!(
            String::from_utf8(out.lock().unwrap().clone()).unwrap(),
            expect
        );
        drop((spool, copy));
        assert_eq!(t.join().unwrap().unwrap(), 1000);
    }

    #[test]
    fn sync_and_close_cut_the_gathering_short() {
        let mut o = opts(u64::MAX, 1 << 20);
        o.gather = Some(Duration::from_secs(3600));
        let (spool, writer) = Spool::new(o, "mem");
        let (sink, out, _) = Gate::new(true);
        let t = std::thread::spawn(move || writer.run(sink));
        assert!(spool.append(|b| b.push(1)));
        assert!(spool.sync(Duration::from_secs(60)));
        // The writer now gathers for an hour; a sync does not wait for it.
        assert!(spool.append(|b| b.push(2)));
        assert!(spool.sync(Duration::from_secs(60)));
        assert_eq!(*out.lock().unwrap(), [1, 2]);
        assert!(spool.append(|b| b.push(3)));
        drop(spool);
        assert_eq!(
            t.join().unwrap().unwrap(),
            3,
            "closing writes the rest at once"
        );
    }

    #[test]
    fn a_stalled_writer_never_blocks_appends_and_a_full_queue_loses_counted_records() {
        // The writer is stuck in its write (a disk under writeback): appends go on, and those
        // past the queue bound are lost and counted, not waited for.
        let (spool, writer) = Spool::new(opts(u64::MAX, 100), "mem");
        let (sink, out, gate) = Gate::new(false);
        let t = std::thread::spawn(move || writer.run(sink));
        assert!(spool.append(|b| b.extend_from_slice(&[1; 10])));
        // Wait until the writer holds the first batch (its queue is empty again).
        while spool.shared.lock().records > 0 {
            std::thread::yield_now();
        }
        let kept = (0..50)
            .filter(|_| spool.append(|b| b.extend_from_slice(&[2; 10])))
            .count();
        assert_eq!(kept, 10, "100 bytes wait at most");
        assert_eq!(spool.lost(), 40);
        Gate::open(&gate);
        drop(spool);
        assert_eq!(t.join().unwrap().unwrap(), 11);
        let out = out.lock().unwrap();
        assert_eq!(out.len(), 110);
        assert!(out[..10].iter().all(|&x| x == 1) && out[10..].iter().all(|&x| x == 2));
    }

    #[test]
    fn the_cap_keeps_whole_records_below_it_and_stops() {
        let (spool, writer) = Spool::new(opts(35, 1 << 20), "mem");
        let (sink, out, _) = Gate::new(true);
        let t = std::thread::spawn(move || writer.run(sink));
        let kept = (0..10)
            .filter(|_| spool.append(|b| b.extend_from_slice(&[7; 10])))
            .count();
        assert_eq!(kept, 3);
        assert!(
            !spool.append(|b| b.push(1)),
            "stopped, even for a record that fits"
        );
        drop(spool);
        assert_eq!(t.join().unwrap().unwrap(), 3);
        assert_eq!(out.lock().unwrap().len(), 30);
    }

    #[test]
    fn past_its_cap_a_sync_still_waits_for_what_was_kept() {
        let (spool, writer) = Spool::new(opts(25, 1 << 20), "mem");
        let (sink, out, gate) = Gate::new(false);
        let t = std::thread::spawn(move || writer.run(sink));
        assert!(spool.append(|b| b.extend_from_slice(&[1; 10])));
        assert!(spool.append(|b| b.extend_from_slice(&[2; 10])));
        assert!(
            !spool.append(|b| b.extend_from_slice(&[3; 10])),
            "beyond the cap"
        );
        assert!(spool.stopped());
        // The writer is held in its write: the kept records are not out yet.
        assert!(!spool.sync(Duration::from_millis(20)));
        Gate::open(&gate);
        assert!(
            spool.sync(Duration::from_secs(60)),
            "the kept records are written"
        );
        assert_eq!(out.lock().unwrap().len(), 20);
        drop(spool);
        assert_eq!(t.join().unwrap().unwrap(), 2);
    }

    #[test]
    fn a_write_error_stops_the_spool_and_is_returned() {
        struct Broken;
        impl Write for Broken {
            fn write(&mut self, _: &[u8]) -> std::io::Result<usize> {
                Err(std::io::Error::other("disk gone"))
            }
            fn flush(&mut self) -> std::io::Result<()> {
                Ok(())
            }
        }
        let (spool, writer) = Spool::new(opts(u64::MAX, 1 << 20), "mem");
        let t = std::thread::spawn(move || writer.run(Broken));
        assert!(spool.append(|b| b.push(1)));
        assert!(
            !spool.sync(Duration::from_secs(10)),
            "not written: the writer ended"
        );
        assert!(!spool.append(|b| b.push(2)), "nothing more is gathered");
        drop(spool);
        assert_eq!(t.join().unwrap().unwrap_err().to_string(), "disk gone");
    }
}
