//! Stopping a gridpoll child at a moment the test chooses, not one the
//! machine's speed chooses: a stderr pipe filled before the child starts,
//! so the child's first write to stderr blocks (and with it the thread that
//! prints, which in gridpoll is the one doing the work) until the test
//! reads; `/proc` says when a thread is blocked there; `SIGINT` is sent
//! with the C library's `kill` (declared here, so no crate and no external
//! `kill` binary). Linux only: `/proc/PID/task/*/{syscall,comm}` and the
//! pipe's `O_NONBLOCK` second opening through `/proc/self/fd`.
#![allow(dead_code)]

use std::io::{PipeReader, PipeWriter, Read, Write};
use std::os::fd::AsRawFd;
use std::os::unix::fs::OpenOptionsExt;
use std::process::Child;
use std::time::{Duration, Instant};

extern "C" {
    fn kill(pid: i32, sig: i32) -> i32;
}

const SIGINT: i32 = 2;
const O_NONBLOCK: i32 = 0o4000;
/// System call numbers as `/proc/PID/task/TID/syscall` shows them.
const SYS_WRITE: &str = if cfg!(target_arch = "aarch64") {
    "64"
} else {
    "1"
};
const SYS_FUTEX: &str = if cfg!(target_arch = "aarch64") {
    "98"
} else {
    "202"
};

/// A system call a thread is blocked in: its number and first argument.
type Call = Option<(String, String)>;

/// Each thread of `pid`: its id, its name and the system call it is
/// blocked in (`None` when running).
fn threads(pid: u32) -> Vec<(String, String, Call)> {
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return Vec::new();
    };
    tasks
        .flatten()
        .map(|t| {
            let call = std::fs::read_to_string(t.path().join("syscall"))
                .ok()
                .and_then(|s| {
                    let mut f = s.split_whitespace();
                    let (n, a) = (f.next()?.to_string(), f.next()?.to_string());
                    n.parse::<u32>().is_ok().then_some((n, a))
                });
            let name = std::fs::read_to_string(t.path().join("comm")).unwrap_or_default();
            (
                t.file_name().to_string_lossy().into_owned(),
                name.trim().to_string(),
                call,
            )
        })
        .collect()
}

/// Sends `SIGINT` (Ctrl-C) to `child` and waits until its handler has run.
/// The handler is the `ctrlc` crate's thread named `ctrl-c`: it waits for
/// the signal (on a semaphore, a futex), then sets gridpoll's stop flag and
/// prints, which, while another thread is stuck in a write to stderr, parks
/// it on the stderr lock: another futex, at another address. So the flag
/// is set once that thread waits in a futex other than the one it waited
/// in before the signal.
pub fn interrupt(child: &Child) {
    let pid = child.id();
    let handlers = || -> Vec<(String, Call)> {
        threads(pid)
            .into_iter()
            .filter(|(_, name, _)| name == "ctrl-c")
            .map(|(tid, _, call)| (tid, call))
            .collect()
    };
    // Its wait before the signal, once it is in it (a thread just started
    // may not be yet).
    let mut before = Vec::new();
    wait_until("the ctrl-c thread waiting for a signal", || {
        before = handlers();
        !before.is_empty() && before.iter().all(|(_, c)| c.is_some())
    });
    send_sigint(child);
    wait_until("the Ctrl-C handler", || {
        threads(pid).iter().any(|(tid, _, call)| {
            before.iter().any(|(t, was)| {
                t == tid && call.as_ref().is_some_and(|(n, _)| n == SYS_FUTEX) && call != was
            })
        })
    });
}

/// Sends `SIGINT` to `child`, nothing more.
pub fn send_sigint(child: &Child) {
    // SAFETY: kill(2) with a pid this process spawned and has not reaped.
    let r = unsafe { kill(child.id() as i32, SIGINT) };
    assert_eq!(r, 0, "kill(SIGINT): {}", std::io::Error::last_os_error());
}

/// Polls `done` every 10 ms until it holds. The limit is a safety net for a
/// broken build (the test then fails with `what`), never the moment tested.
pub fn wait_until(what: &str, mut done: impl FnMut() -> bool) {
    let start = Instant::now();
    while !done() {
        assert!(
            start.elapsed() < Duration::from_secs(600),
            "still waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Whether a thread of process `pid` is inside `write(2, …)`: blocked on
/// the full stderr pipe.
pub fn blocked_on_stderr(pid: u32) -> bool {
    threads(pid).iter().any(|(_, _, c)| {
        c.as_ref()
            .is_some_and(|(n, a)| n == SYS_WRITE && a == "0x2")
    })
}

/// The read end of a stderr pipe that was full when the child started:
/// `filler` bytes of `#` come before anything the child wrote.
pub struct Stalled {
    reader: PipeReader,
    filler: usize,
}

/// A pipe filled to the brim, and its write end for the child's stderr.
pub fn stalled_stderr() -> (Stalled, PipeWriter) {
    let (reader, writer) = std::io::pipe().expect("pipe");
    // A second open file description of the same pipe, non-blocking, so
    // that filling it never blocks the test; the child's stays blocking.
    let mut fill = std::fs::OpenOptions::new()
        .write(true)
        .custom_flags(O_NONBLOCK)
        .open(format!("/proc/self/fd/{}", writer.as_raw_fd()))
        .expect("the pipe reopened through /proc");
    let mut filler = 0;
    for chunk in [4096usize, 1] {
        let bytes = vec![b'#'; chunk];
        loop {
            match fill.write(&bytes) {
                Ok(n) => filler += n,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                Err(e) => panic!("filling the pipe: {e}"),
            }
        }
    }
    assert!(filler >= 4096, "a pipe holds at least a page: {filler}");
    (Stalled { reader, filler }, writer)
}

impl Stalled {
    /// Reads everything until the child has exited (and closed stderr), and
    /// returns what the child wrote, the filler stripped.
    pub fn release(mut self) -> String {
        let mut all = Vec::new();
        self.reader.read_to_end(&mut all).expect("stderr readable");
        assert!(all.len() >= self.filler && all[..self.filler].iter().all(|&b| b == b'#'));
        String::from_utf8_lossy(&all[self.filler..]).into_owned()
    }

    /// Waits until `child` is blocked writing its first line into this full
    /// pipe (`what` names the line for the safety net), sends it Ctrl-C
    /// there, and returns what it wrote with the filler stripped.
    pub fn interrupt_at_first_line(self, child: &Child, what: &str) -> String {
        let pid = child.id();
        wait_until(what, || blocked_on_stderr(pid));
        interrupt(child);
        self.release()
    }
}
