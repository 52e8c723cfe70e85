//! Remote control over OSC/UDP: a plain UDP client starts a recording with a pseudonym and task, sets
//! a marker, asks for the status and stops it, and the session on disk has all of it; every command,
//! a wrong one too, is answered.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::net::UdpSocket;
use std::time::{Duration, Instant};

use handmocap_session::acquisition::{Backend, Connection, Source};
use handmocap_session::device::sim::{ScenarioKind, SimConfig};
use handmocap_session::recording::SessionMeta;
use rosc::{OscMessage, OscPacket, OscType};

/// Sends one OSC message and returns the answer's address and arguments.
fn ask(
    client: &UdpSocket,
    to: std::net::SocketAddr,
    addr: &str,
    args: &[&str],
) -> (String, Vec<OscType>) {
    let m = OscPacket::Message(OscMessage {
        addr: addr.to_owned(),
        args: args
            .iter()
            .map(|a| OscType::String((*a).to_owned()))
            .collect(),
    });
    client
        .send_to(&rosc::encoder::encode(&m).unwrap(), to)
        .unwrap();
    let mut buf = [0u8; 4096];
    let (n, from) = client.recv_from(&mut buf).expect("an answer");
    assert_eq!(from, to);
    match rosc::decoder::decode_udp(&buf[..n]).unwrap().1 {
        OscPacket::Message(m) => (m.addr, m.args),
        other => panic!("{other:?}"),
    }
}

fn text(args: &[OscType], k: usize) -> String {
    match &args[k] {
        OscType::String(s) => s.clone(),
        other => panic!("argument {k} is {other:?}"),
    }
}

#[test]
fn a_session_started_marked_and_stopped_over_udp_only_is_on_disk() {
    let store = tempfile::tempdir().unwrap();
    let backend = Backend::start(Some(Source::Sim(SimConfig {
        scenario: ScenarioKind::Fist,
        ..SimConfig::default()
    })));
    let remote = backend
        .remote_control("127.0.0.1:0".parse().unwrap(), store.path().to_owned())
        .unwrap();
    let to = remote.local_addr();
    assert!(to.ip().is_loopback());
    let client = UdpSocket::bind("127.0.0.1:0").unwrap();
    client
        .set_read_timeout(Some(Duration::from_secs(15)))
        .unwrap();

    // Before anything streams, or with a wrong command, the answer says what to do.
    let (addr, args) = ask(&client, to, "/handmocap/record/stop", &[]);
    assert_eq!(
        (addr.as_str(), text(&args, 1).as_str()),
        ("/handmocap/reply", "error")
    );
    assert!(text(&args, 2).contains("not recording"), "{args:?}");
    let (_, args) = ask(&client, to, "/handmocap/jump", &[]);
    assert_eq!(text(&args, 1), "error");
    assert!(
        text(&args, 2).contains("/handmocap/record/start"),
        "{args:?}"
    );
    client.send_to(b"not osc", to).unwrap();
    let mut buf = [0u8; 1024];
    let n = client.recv(&mut buf).unwrap();
    let OscPacket::Message(m) = rosc::decoder::decode_udp(&buf[..n]).unwrap().1 else {
        panic!("no message");
    };
    assert_eq!(text(&m.args, 1), "error");

    let end = Instant::now() + Duration::from_secs(20);
    while !matches!(backend.status().connection, Connection::Streaming) {
        assert!(Instant::now() < end, "{:?}", backend.status().connection);
        std::thread::sleep(Duration::from_millis(20));
    }
    let (_, args) = ask(&client, to, "/handmocap/record/start", &["P09", "fist"]);
    assert_eq!(text(&args, 1), "ok", "{args:?}");
    let dir = std::path::PathBuf::from(text(&args, 2));
    assert!(dir.starts_with(store.path()), "{}", dir.display());
    let (_, again) = ask(&client, to, "/handmocap/record/start", &[]);
    assert!(text(&again, 2).contains("already recording"), "{again:?}");

    std::thread::sleep(Duration::from_millis(1500));
    let (_, args) = ask(&client, to, "/handmocap/marker", &["grasp"]);
    assert_eq!(
        (text(&args, 1), text(&args, 2)),
        ("ok".into(), "grasp".into())
    );
    std::thread::sleep(Duration::from_millis(1000));
    let (addr, status) = ask(&client, to, "/handmocap/status", &[]);
    assert_eq!(addr, "/handmocap/status");
    assert_eq!(text(&status, 0), "streaming");
    assert_eq!(status[1], OscType::Int(1));
    let OscType::Double(elapsed) = status[2] else {
        panic!("{status:?}")
    };
    assert!(elapsed > 2.0, "{elapsed}");
    assert_eq!(text(&status, 3), dir.display().to_string());
    assert_eq!(status[4], OscType::Int(1));

    let (_, args) = ask(&client, to, "/handmocap/record/stop", &[]);
    assert_eq!(text(&args, 1), "ok", "{args:?}");
    assert_eq!(text(&args, 2), dir.display().to_string());
    assert_eq!(remote.answered(), 8);

    let meta = SessionMeta::read(&dir).unwrap();
    assert!(meta.closed_cleanly);
    assert_eq!(meta.patient_pseudonym.as_deref(), Some("P09"));
    assert_eq!(meta.task.as_deref(), Some("fist"));
    assert_eq!(meta.markers.len(), 1);
    assert_eq!(meta.markers[0].label, "grasp");
    assert!(meta.markers[0].t_s > 1.0, "{:?}", meta.markers);
    let duration = meta.duration_s.unwrap();
    assert!(duration > elapsed, "{duration} s");
}
