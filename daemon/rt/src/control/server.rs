//! The control server: an accepting thread and one small thread per client, all off the RT
//! thread, none of which can be held up by a client.
//!
//! - At most [`MAX_CLIENTS`] at once; one more is answered "busy" and closed.
//! - Lines are bounded ([`MAX_LINE_BYTES`]); a longer one is answered, counted, and its
//!   connection closed. Invalid UTF-8 is answered and counted.
//! - Each read waits at most [`POLL`] (then the thread looks at the stop flag), each write at
//!   most [`WRITE_TIMEOUT`]; a client with no complete line for [`IDLE_TIMEOUT`] is closed.
//! - At stop, every client socket is shut down (which wakes a blocked read or write at once)
//!   and every thread joined, so the daemon's exit never waits on a client.

use std::io::Write;
use std::net::Shutdown;
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, OnceLock, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam_channel::{bounded, Receiver, RecvTimeoutError, SendTimeoutError, Sender};
use serde::Serialize;

use super::line_reader::{LineReader, Next, MAX_LINE_BYTES};
use super::request::{parse_request, EventLimits};
use super::socket_path::{bind_socket, current_uid, peer_uid, BoundSocket};
use super::{ControlPort, Snapshot};
use crate::lockstep::Event;
use rotorhil_protocol::v2::Manifest;

/// Clients served at once; each costs a thread with a [`CLIENT_STACK_BYTES`] stack (locked
/// memory under `mlockall`) and at most one line buffer.
pub const MAX_CLIENTS: usize = 16;

/// A client that sends no complete line for this long is closed (it holds one of the slots).
pub const IDLE_TIMEOUT: Duration = Duration::from_secs(60);

/// A reply the client does not take within this long closes its connection.
pub const WRITE_TIMEOUT: Duration = Duration::from_secs(5);

/// How long a read waits before the client's thread looks at the stop flag again.
pub const POLL: Duration = Duration::from_millis(100);

/// How long a change waits to be taken and confirmed by the loop.
pub const LOOP_WAIT: Duration = Duration::from_secs(5);

/// serde_json nests at most 128 levels, so a small stack is plenty.
const CLIENT_STACK_BYTES: usize = 256 * 1024;

/// The accepting thread's pause between two looks at a quiet listener.
const ACCEPT_POLL: Duration = Duration::from_millis(10);

/// Waits on the loop are cut into slices this long, to see the stop flag.
const SLICE: Duration = Duration::from_millis(50);

/// Records of answered requests waiting for whoever took [`ControlServer::request_log`]
/// (the live view); past this many the newest are dropped, never waited for.
pub const REQUEST_LOG: usize = 256;

/// A logged request quotes at most this many characters of its line (a line may be 64 KiB).
const LOGGED_CHARS: usize = 300;

/// One answered request that asked for a change (not `stats`), from any source: what the
/// daemon's log and the live view's `/rotorhil/events` show.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RequestRecord {
    /// Who asked: `control socket (uid 1000)`, `viewer client 3`.
    pub source: String,
    /// The request line as received (at most [`LOGGED_CHARS`] characters of it).
    pub request: String,
    /// The step it was applied at; none when refused.
    pub applied_at_step: Option<u64>,
    /// Why it was refused; none when applied.
    pub error: Option<String>,
}

/// The server's side, running on its own threads.
pub struct ControlServer {
    pub path: PathBuf,
    /// Request lines answered with an error: bad JSON, out of range, not UTF-8, too long.
    pub rejected_lines: Arc<AtomicU64>,
    /// Of those, `fault` and `clear_fault` requests (also counted in the run's faults).
    pub refused_faults: Arc<AtomicU64>,
    shared: Arc<Shared>,
    acceptor: Option<JoinHandle<()>>,
}

/// What the client threads share.
struct Shared {
    stop: AtomicBool,
    rejected: Arc<AtomicU64>,
    refused_faults: Arc<AtomicU64>,
    limits: EventLimits,
    /// Names the snapshot's channels in `stats`.
    manifest: Manifest,
    uid: u32,
    /// One change at a time goes to the loop and waits for its acknowledgement.
    submit: Mutex<Submitter>,
    snapshot: Mutex<Newest>,
    /// Where answered requests are recorded, once someone asked for them.
    records: OnceLock<Sender<RequestRecord>>,
}

struct Submitter {
    events: Sender<(u64, Event)>,
    acks: Receiver<(u64, u64)>,
    next_id: u64,
}

/// The newest snapshot the loop offered.
struct Newest {
    offers: Receiver<Snapshot>,
    latest: Snapshot,
}

struct Client {
    stream: UnixStream,
    thread: JoinHandle<()>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

fn error(message: &str) -> String {
    serde_json::json!({"ok": false, "error": message}).to_string()
}

impl ControlServer {
    /// Claims `path` (see [`bind_socket`]: only a dead socket of ours is ever replaced), mode
    /// 0600, and starts serving; `stats` names the channels by `manifest`. Returns the server
    /// and the loop's port.
    pub fn start(
        path: &Path,
        limits: impl Into<EventLimits>,
        manifest: &Manifest,
    ) -> std::io::Result<(ControlServer, ControlPort)> {
        let limits = limits.into();
        let socket = bind_socket(path)?;
        socket.listener.set_nonblocking(true)?;
        let (event_tx, event_rx) = bounded(64);
        let (ack_tx, ack_rx) = bounded(64);
        let (snap_tx, snap_rx) = bounded(1);
        let rejected = Arc::new(AtomicU64::new(0));
        let refused_faults = Arc::new(AtomicU64::new(0));
        let shared = Arc::new(Shared {
            stop: AtomicBool::new(false),
            rejected: Arc::clone(&rejected),
            refused_faults: Arc::clone(&refused_faults),
            limits,
            manifest: *manifest,
            uid: current_uid(),
            submit: Mutex::new(Submitter {
                events: event_tx,
                acks: ack_rx,
                next_id: 0,
            }),
            snapshot: Mutex::new(Newest {
                offers: snap_rx.clone(),
                latest: Snapshot::default(),
            }),
            records: OnceLock::new(),
        });
        let acceptor = {
            let shared = Arc::clone(&shared);
            std::thread::Builder::new()
                .name("rotorhil-control".into())
                .spawn(move || accept_loop(&shared, socket))?
        };
        Ok((
            ControlServer {
                path: path.to_owned(),
                rejected_lines: rejected,
                refused_faults,
                shared,
                acceptor: Some(acceptor),
            },
            ControlPort {
                events: event_rx,
                acks: ack_tx,
                snapshots: snap_tx,
                stale: snap_rx,
            },
        ))
    }
}

impl ControlServer {
    /// A handle other threads answer requests through (the live view's viewer control): the
    /// same parsing, limits, queue to the loop and logging as a socket line.
    pub fn handle(&self) -> ControlHandle {
        ControlHandle(Arc::clone(&self.shared))
    }

    /// The record of every answered change request from now on, from every source (at most
    /// [`REQUEST_LOG`] unread; the newest beyond are dropped). None if already taken.
    pub fn request_log(&self) -> Option<Receiver<RequestRecord>> {
        let (tx, rx) = bounded(REQUEST_LOG);
        self.shared.records.set(tx).ok().map(|()| rx)
    }

    /// Ends every wait on the loop at once ("the run is ending") and stops serving: for when
    /// the loop is over, so no request waits the full [`LOOP_WAIT`] for an answer that cannot
    /// come. Dropping the server does this too, and joins its threads.
    pub fn stop_serving(&self) {
        self.shared.stop.store(true, Ordering::Relaxed);
    }
}

/// A way into the control API that is not the socket: requests answered exactly as socket
/// lines are (the same parsing and limits, one change at a time to the loop, the same reply),
/// logged with their source. Answering may wait up to [`LOOP_WAIT`] for the loop: call it from
/// a thread that may block.
#[derive(Clone)]
pub struct ControlHandle(Arc<Shared>);

impl std::fmt::Debug for ControlHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ControlHandle").finish_non_exhaustive()
    }
}

impl ControlHandle {
    /// The reply to one request (the bytes of one socket line, without its newline), asked by
    /// `source`. An empty request is answered with an error, a longer one than
    /// [`MAX_LINE_BYTES`] is refused unread, like on the socket.
    pub fn answer(&self, request: &[u8], source: &str) -> String {
        if request.len() > MAX_LINE_BYTES {
            self.0.rejected.fetch_add(1, Ordering::Relaxed);
            let why = format!(
                "request longer than {MAX_LINE_BYTES} bytes ({} bytes)",
                request.len()
            );
            self.0.record(
                source,
                &String::from_utf8_lossy(&request[..LOGGED_CHARS]),
                Err(&why),
            );
            return error(&why);
        }
        self.0.answer_bytes(request, source).unwrap_or_else(|| {
            self.0.rejected.fetch_add(1, Ordering::Relaxed);
            let why = "empty request: expected a request, e.g. {\"cmd\":\"stats\"}";
            self.0.record(source, "", Err(why));
            error(why)
        })
    }

    /// Refuses a request without looking at it (e.g. the caller's queue is full), logged like
    /// any refusal; it is not counted as a rejected line (nothing was wrong with it).
    pub fn refuse(&self, request: &[u8], source: &str, why: &str) -> String {
        let shown = String::from_utf8_lossy(&request[..request.len().min(LOGGED_CHARS * 4)]);
        self.0.record(source, &shown, Err(why));
        error(why)
    }

    /// The newest snapshot the loop published (what `stats` answers).
    pub fn snapshot(&self) -> Snapshot {
        self.0.newest()
    }

    /// The limits every request is checked against.
    pub fn limits(&self) -> &EventLimits {
        &self.0.limits
    }
}

impl Drop for ControlServer {
    /// Stops serving: ends within about [`POLL`] + [`SLICE`] whatever the clients do, and
    /// removes the socket if it is still the one we created.
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.acceptor.take() {
            let _ = h.join();
        }
    }
}

fn accept_loop(shared: &Arc<Shared>, socket: BoundSocket) {
    let mut clients: Vec<Client> = Vec::new();
    while !shared.stop.load(Ordering::Relaxed) {
        let (done, live): (Vec<_>, Vec<_>) =
            clients.into_iter().partition(|c| c.thread.is_finished());
        for c in done {
            let _ = c.thread.join();
        }
        clients = live;
        match socket.listener.accept() {
            Ok((stream, _)) => admit(shared, stream, &mut clients),
            Err(_) => std::thread::sleep(ACCEPT_POLL),
        }
    }
    for c in &clients {
        let _ = c.stream.shutdown(Shutdown::Both);
    }
    for c in clients {
        let _ = c.thread.join();
    }
    drop(socket);
}

/// Whether a refused line asked for a fault or a clear (`"cmd"` is `fault` or `clear_fault`).
fn is_fault_request(line: &str) -> bool {
    serde_json::from_str::<serde_json::Value>(line)
        .ok()
        .and_then(|v| v.get("cmd").and_then(|c| c.as_str()).map(str::to_owned))
        .is_some_and(|c| c == "fault" || c == "clear_fault")
}

/// Sends one reply line to a client that is about to be closed.
fn refuse(mut stream: &UnixStream, why: &str) {
    let _ = stream.set_write_timeout(Some(Duration::from_millis(100)));
    let _ = stream.write_all(format!("{}\n", error(why)).as_bytes());
}

fn admit(shared: &Arc<Shared>, stream: UnixStream, clients: &mut Vec<Client>) {
    if stream.set_nonblocking(false).is_err()
        || stream.set_read_timeout(Some(POLL)).is_err()
        || stream.set_write_timeout(Some(WRITE_TIMEOUT)).is_err()
    {
        return;
    }
    // The socket is 0600, so only we and root can connect; check anyway, in case its mode was
    // changed behind our back.
    let uid = match peer_uid(&stream) {
        Ok(uid) if uid == shared.uid || uid == 0 => uid,
        Ok(uid) => {
            return refuse(
                &stream,
                &format!(
                    "refused: uid {uid} may not control a daemon of uid {}",
                    shared.uid
                ),
            )
        }
        Err(_) => return,
    };
    if clients.len() >= MAX_CLIENTS {
        return refuse(
            &stream,
            &format!("busy: {MAX_CLIENTS} clients are connected; try again later"),
        );
    }
    let Ok(handle) = stream.try_clone() else {
        return;
    };
    let client_shared = Arc::clone(shared);
    let spawned = std::thread::Builder::new()
        .name("rotorhil-control-client".into())
        .stack_size(CLIENT_STACK_BYTES)
        .spawn(move || client_shared.serve(&stream, &format!("control socket (uid {uid})")));
    if let Ok(thread) = spawned {
        clients.push(Client {
            stream: handle,
            thread,
        });
    }
}

impl Shared {
    /// Serves one client line by line until it leaves, misbehaves, idles or the server stops.
    fn serve(&self, stream: &UnixStream, source: &str) {
        let mut writer = stream;
        let mut reader = LineReader::new(stream, MAX_LINE_BYTES);
        let mut last_line = Instant::now();
        while !self.stop.load(Ordering::Relaxed) {
            let (reply, close) = match reader.next_line() {
                Ok(Next::Line(bytes)) => {
                    last_line = Instant::now();
                    match self.answer_bytes(&bytes, source) {
                        Some(reply) => (reply, false),
                        None => continue,
                    }
                }
                Ok(Next::TooLong) => {
                    self.rejected.fetch_add(1, Ordering::Relaxed);
                    self.record(
                        source,
                        "",
                        Err(&format!("request line longer than {MAX_LINE_BYTES} bytes")),
                    );
                    (
                        error(&format!(
                            "request line longer than {MAX_LINE_BYTES} bytes: closing the connection"
                        )),
                        true,
                    )
                }
                Ok(Next::Timeout) if last_line.elapsed() >= IDLE_TIMEOUT => (
                    error(&format!(
                        "no request for {} s: closing the connection",
                        IDLE_TIMEOUT.as_secs()
                    )),
                    true,
                ),
                Ok(Next::Timeout) => continue,
                Ok(Next::Eof) | Err(_) => break,
            };
            if writer.write_all(format!("{reply}\n").as_bytes()).is_err() || close {
                break;
            }
        }
        let _ = stream.shutdown(Shutdown::Both);
    }

    /// The reply to one line (none to a blank one).
    fn answer_bytes(&self, bytes: &[u8], source: &str) -> Option<String> {
        match std::str::from_utf8(bytes) {
            Ok(line) if line.trim().is_empty() => None,
            Ok(line) => Some(self.answer(line.trim(), source)),
            Err(e) => {
                self.rejected.fetch_add(1, Ordering::Relaxed);
                let why = format!(
                    "request line is not valid UTF-8 (at byte {})",
                    e.valid_up_to()
                );
                self.record(source, &String::from_utf8_lossy(bytes), Err(&why));
                Some(error(&why))
            }
        }
    }

    fn answer(&self, line: &str, source: &str) -> String {
        let request = match parse_request(line, &self.limits) {
            Ok(r) => r,
            Err(e) => {
                self.rejected.fetch_add(1, Ordering::Relaxed);
                if is_fault_request(line) {
                    self.refused_faults.fetch_add(1, Ordering::Relaxed);
                }
                self.record(source, line, Err(&e));
                return error(&e);
            }
        };
        let Some(event) = request.event() else {
            tracing::debug!(source, "control: stats");
            let stats = self.newest().to_json(&self.manifest);
            return serde_json::json!({"ok": true, "stats": stats}).to_string();
        };
        let result = self.submit(event);
        self.record(source, line, result);
        match result {
            Ok(step) => serde_json::json!({"ok": true, "applied_at_step": step}).to_string(),
            Err(e) => error(e),
        }
    }

    /// The newest snapshot the loop offered.
    fn newest(&self) -> Snapshot {
        let mut newest = lock(&self.snapshot);
        while let Ok(s) = newest.offers.try_recv() {
            newest.latest = s;
        }
        newest.latest
    }

    /// Logs an answered change request (the daemon's log, and the request log if taken).
    fn record(&self, source: &str, line: &str, outcome: Result<u64, &str>) {
        let request = match line.char_indices().nth(LOGGED_CHARS) {
            Some((cut, _)) => format!("{}…", &line[..cut]),
            None => line.to_owned(),
        };
        match outcome {
            Ok(step) => tracing::info!(source, request, step, "control: applied"),
            Err(error) => tracing::warn!(source, request, error, "control: refused"),
        }
        if let Some(tx) = self.records.get() {
            let _ = tx.try_send(RequestRecord {
                source: source.to_owned(),
                request,
                applied_at_step: outcome.ok(),
                error: outcome.err().map(str::to_owned),
            });
        }
    }

    /// Hands a change to the loop and waits for the step it was applied at.
    fn submit(&self, event: Event) -> Result<u64, &'static str> {
        let mut s = lock(&self.submit);
        s.next_id += 1;
        let id = s.next_id;
        let deadline = Instant::now() + LOOP_WAIT;
        let mut item = (id, event);
        loop {
            match s.events.send_timeout(item, SLICE) {
                Ok(()) => break,
                Err(SendTimeoutError::Timeout(back)) => {
                    if self.stop.load(Ordering::Relaxed) {
                        return Err("the run is ending");
                    }
                    if Instant::now() >= deadline {
                        return Err("the loop is not taking requests");
                    }
                    item = back;
                }
                Err(SendTimeoutError::Disconnected(_)) => return Err("the run has ended"),
            }
        }
        loop {
            match s.acks.recv_timeout(SLICE) {
                Ok((ack, step)) if ack == id => return Ok(step),
                Ok(_) => continue,
                Err(RecvTimeoutError::Timeout) => {
                    if self.stop.load(Ordering::Relaxed) {
                        return Err("the run is ending (the change may not have been applied)");
                    }
                    if Instant::now() >= deadline {
                        return Err("queued, but the loop did not confirm within 5 s");
                    }
                }
                Err(RecvTimeoutError::Disconnected) => return Err("the run has ended"),
            }
        }
    }
}
