//! Remote control over OSC/UDP (docs/STREAM.md): another program (a stimulator's controller, an
//! experiment script, LabRecorder's host) starts and stops recordings, sets markers, starts the
//! attachment check and asks for the status. Off unless asked for; the app listens on loopback
//! unless told otherwise. Every command is answered to the address it came from.
//!
//! The server drives the acquisition service as the UI does, by its [`Command`]s, and reads its
//! status; the one command the UI must carry out (the attachment check is a guided screen) is handed
//! to the UI as a [`UiRequest`].

use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, Sender};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use rosc::{OscMessage, OscPacket, OscType};

use super::status::{Shared, lock};
use super::{Command, Connection};
use crate::recording::SessionMeta;

/// The port the app offers by default (loopback only).
pub const DEFAULT_REMOTE_PORT: u16 = 9100;
/// Address prefix of every command and reply.
pub const PREFIX: &str = "/handmocap";
/// The reply to every command but `status`: command, `ok` or `error`, detail.
pub const REPLY_ADDRESS: &str = "/handmocap/reply";
/// The reply to `status`.
pub const STATUS_ADDRESS: &str = "/handmocap/status";
/// How long a start or stop may take before the command is answered with an error.
const ANSWER_WITHIN: Duration = Duration::from_secs(10);

/// What the UI must do for a remote command.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum UiRequest {
    /// Open the Check screen and start the guided attachment check.
    StartCheck,
}

/// Why the server could not start.
#[derive(Debug, thiserror::Error)]
#[error(
    "remote control cannot listen on {addr}: {}. Choose another port, or stop the program that \
     uses it",
    crate::words::io_words(source)
)]
pub struct RemoteError {
    pub addr: SocketAddr,
    pub source: std::io::Error,
}

/// The running server; dropping it stops it.
#[derive(Debug)]
pub struct RemoteControl {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    answered: Arc<AtomicU64>,
    ui: Receiver<UiRequest>,
    thread: Option<JoinHandle<()>>,
}

impl RemoteControl {
    /// Listens on `bind`; recordings started remotely go to the store at `sessions_root`.
    pub(super) fn start(
        bind: SocketAddr,
        commands: Sender<Command>,
        status: Arc<Mutex<Shared>>,
        sessions_root: PathBuf,
    ) -> Result<RemoteControl, RemoteError> {
        let fail = |source| RemoteError { addr: bind, source };
        let socket = UdpSocket::bind(bind).map_err(fail)?;
        socket
            .set_read_timeout(Some(Duration::from_millis(100)))
            .map_err(fail)?;
        let addr = socket.local_addr().map_err(fail)?;
        let stop = Arc::new(AtomicBool::new(false));
        let answered = Arc::new(AtomicU64::new(0));
        let (ui_tx, ui) = std::sync::mpsc::channel();
        let mut server = Server {
            socket,
            commands,
            status,
            sessions_root,
            ui: ui_tx,
            answered: answered.clone(),
        };
        let st = stop.clone();
        let thread = std::thread::Builder::new()
            .name("remote-control".into())
            .spawn(move || server.run(&st))
            .map_err(fail)?;
        Ok(RemoteControl {
            addr,
            stop,
            answered,
            ui,
            thread: Some(thread),
        })
    }

    /// Where it listens (the port is the one asked for, or the OS's choice for port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Commands answered so far.
    pub fn answered(&self) -> u64 {
        self.answered.load(Ordering::Relaxed)
    }

    /// What the UI must do, since the last call.
    pub fn ui_requests(&self) -> Vec<UiRequest> {
        self.ui.try_iter().collect()
    }
}

impl Drop for RemoteControl {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

struct Server {
    socket: UdpSocket,
    commands: Sender<Command>,
    status: Arc<Mutex<Shared>>,
    sessions_root: PathBuf,
    ui: Sender<UiRequest>,
    answered: Arc<AtomicU64>,
}

/// One answer: `ok` with a detail, or `error` with what went wrong and what to do.
type Answer = Result<String, String>;

impl Server {
    fn run(&mut self, stop: &AtomicBool) {
        let mut buf = vec![0u8; 65_536];
        while !stop.load(Ordering::Relaxed) {
            let (n, from) = match self.socket.recv_from(&mut buf) {
                Ok(got) => got,
                Err(_) => continue,
            };
            let Some(data) = buf.get(..n) else {
                continue;
            };
            let reply = match rosc::decoder::decode_udp(data) {
                Ok((_, OscPacket::Message(m))) => self.handle(&m),
                Ok((_, OscPacket::Bundle(_))) => reply(
                    "?",
                    Err("OSC bundles are not taken: send each command as one message".into()),
                ),
                Err(e) => reply(
                    "?",
                    Err(format!(
                        "not an OSC message ({e}): send e.g. {PREFIX}/status as OSC 1.0"
                    )),
                ),
            };
            // Counted before it is sent: a client that has its answer sees it counted.
            self.answered.fetch_add(1, Ordering::Relaxed);
            if let Ok(bytes) = rosc::encoder::encode(&OscPacket::Message(reply)) {
                let _ = self.socket.send_to(&bytes, from);
            }
        }
    }

    fn handle(&mut self, m: &OscMessage) -> OscMessage {
        let command = m.addr.strip_prefix(PREFIX).unwrap_or(&m.addr);
        let command = command.trim_start_matches('/');
        let strings: Vec<&str> = m
            .args
            .iter()
            .filter_map(|a| match a {
                OscType::String(s) => Some(s.as_str()),
                _ => None,
            })
            .collect();
        let answer = match command {
            "record/start" => self.start(strings.first(), strings.get(1)),
            "record/stop" => self.stop(),
            "marker" => self.marker(strings.first()),
            "check/start" => self.start_check(),
            "status" => return self.status_reply(),
            _ => Err(format!(
                "unknown command '{}': the commands are {PREFIX}/record/start [pseudonym] [task], \
                 {PREFIX}/record/stop, {PREFIX}/marker [label], {PREFIX}/check/start and \
                 {PREFIX}/status",
                m.addr
            )),
        };
        reply(command, answer)
    }

    fn snapshot<T>(&self, f: impl FnOnce(&super::Status) -> T) -> T {
        f(&lock(&self.status).status)
    }

    /// Waits until `done` says something about the status, or answers with a timeout.
    fn wait(&self, what: &str, done: impl Fn(&super::Status) -> Option<Answer>) -> Answer {
        let end = Instant::now() + ANSWER_WITHIN;
        while Instant::now() < end {
            if let Some(a) = self.snapshot(&done) {
                return a;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        Err(format!(
            "the base unit did not {what} within {} s; see the app's status line",
            ANSWER_WITHIN.as_secs()
        ))
    }

    fn start(&mut self, pseudonym: Option<&&str>, task: Option<&&str>) -> Answer {
        let (streaming, recording, saved_before) = self.snapshot(|s| {
            (
                matches!(s.connection, Connection::Streaming),
                s.recording.as_ref().map(|r| r.dir.clone()),
                s.saved.clone(),
            )
        });
        if let Some(dir) = recording {
            return Err(format!(
                "already recording into {}: stop that recording first",
                dir.display()
            ));
        }
        if !streaming {
            return Err(
                "no base unit is streaming: connect one (the app's Connect screen) first".into(),
            );
        }
        let text = |t: Option<&&str>| t.map(|t| t.trim().to_owned()).filter(|t| !t.is_empty());
        let meta = SessionMeta {
            patient_pseudonym: text(pseudonym),
            task: text(task),
            ..SessionMeta::default()
        };
        let _ = self.commands.send(Command::StartRecording {
            root: self.sessions_root.clone(),
            meta: Box::new(meta),
        });
        self.wait("start recording", |s| match (&s.recording, &s.saved) {
            (Some(r), _) => Some(Ok(r.dir.display().to_string())),
            (None, Some(Err(e))) if s.saved != saved_before => Some(Err(e.clone())),
            _ => None,
        })
    }

    fn stop(&mut self) -> Answer {
        if self.snapshot(|s| s.recording.is_none()) {
            return Err("not recording: start a recording first".into());
        }
        let _ = self.commands.send(Command::StopRecording);
        self.wait("finish the recording", |s| match (&s.recording, &s.saved) {
            (None, Some(Ok(dir))) => Some(Ok(dir.display().to_string())),
            (None, Some(Err(e))) => Some(Err(e.clone())),
            _ => None,
        })
    }

    fn marker(&mut self, label: Option<&&str>) -> Answer {
        let Some(markers) = self.snapshot(|s| s.recording.as_ref().map(|r| r.markers)) else {
            return Err("not recording: markers belong to a recording; start one first".into());
        };
        let label = label
            .map(|l| l.trim().to_owned())
            .filter(|l| !l.is_empty())
            .unwrap_or_else(|| format!("marker {}", markers + 1));
        let _ = self.commands.send(Command::Marker(label.clone()));
        Ok(label)
    }

    fn start_check(&mut self) -> Answer {
        if !self.snapshot(|s| matches!(s.connection, Connection::Streaming)) {
            return Err(
                "no base unit is streaming: connect one before the attachment check".into(),
            );
        }
        self.ui
            .send(UiRequest::StartCheck)
            .map_err(|_| "the app's window is closed".to_owned())?;
        Ok("the attachment check starts on the Check screen".into())
    }

    fn status_reply(&self) -> OscMessage {
        let args = self.snapshot(|s| {
            let connection = match &s.connection {
                Connection::Disconnected => "disconnected".to_owned(),
                Connection::Connecting => "connecting".to_owned(),
                Connection::Streaming => "streaming".to_owned(),
                Connection::Reconnecting(why) => format!("reconnecting: {why}"),
                Connection::Failed(why) => format!("failed: {why}"),
            };
            let r = s.recording.as_ref();
            vec![
                OscType::String(connection),
                OscType::Int(i32::from(r.is_some())),
                OscType::Double(r.map_or(0.0, |r| r.elapsed_s)),
                OscType::String(r.map_or(String::new(), |r| r.dir.display().to_string())),
                OscType::Int(r.map_or(0, |r| i32::try_from(r.markers).unwrap_or(i32::MAX))),
                OscType::Double(s.stream_time_s),
            ]
        });
        OscMessage {
            addr: STATUS_ADDRESS.to_owned(),
            args,
        }
    }
}

fn reply(command: &str, answer: Answer) -> OscMessage {
    let (state, detail) = match answer {
        Ok(d) => ("ok", d),
        Err(e) => ("error", e),
    };
    OscMessage {
        addr: REPLY_ADDRESS.to_owned(),
        args: vec![
            OscType::String(command.to_owned()),
            OscType::String(state.to_owned()),
            OscType::String(detail),
        ],
    }
}
