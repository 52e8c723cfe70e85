//! The device thread behind the app: opens a USB base unit if one is present, else the simulator in real
//! time, streams, and publishes a [`LiveStatus`] snapshot. Stops when dropped.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

use crate::device::link::{Link, LinkItem};
use crate::device::sim::{Pacing, SimConfig, SimTransport};
use crate::device::{READ_TIMEOUT, Transport, list_devices};
use crate::protocol::{Decoded, DeviceMessage, ImuConfig, ImuId};

/// One row of the live IMU table.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ImuRow {
    pub id: u8,
    pub location: String,
    pub acc_gyr: u64,
    pub mag: u64,
    pub lost: u64,
}

/// What the UI shows about the device.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LiveStatus {
    pub device: String,
    pub state: String,
    pub usb_note: Option<String>,
    pub stream_time_s: f64,
    pub imus: Vec<ImuRow>,
}

/// A running device thread.
pub struct LiveSource {
    status: Arc<Mutex<LiveStatus>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl LiveSource {
    /// The simulator (the embedded default) streaming in real time.
    pub fn start_default() -> LiveSource {
        let status = Arc::new(Mutex::new(LiveStatus {
            usb_note: list_devices().usb_unavailable,
            state: "starting".into(),
            ..LiveStatus::default()
        }));
        let stop = Arc::new(AtomicBool::new(false));
        let (s, st) = (status.clone(), stop.clone());
        let thread = std::thread::Builder::new()
            .name("device".into())
            .spawn(move || run_sim(&s, &st))
            .ok();
        LiveSource {
            status,
            stop,
            thread,
        }
    }

    pub fn status(&self) -> Arc<Mutex<LiveStatus>> {
        self.status.clone()
    }
}

impl Drop for LiveSource {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn update(status: &Mutex<LiveStatus>, f: impl FnOnce(&mut LiveStatus)) {
    match status.lock() {
        Ok(mut s) => f(&mut s),
        Err(poisoned) => f(&mut poisoned.into_inner()),
    }
}

fn run_sim(status: &Mutex<LiveStatus>, stop: &AtomicBool) {
    let transport = match SimTransport::new(&SimConfig::default(), Pacing::RealTime) {
        Ok(t) => t,
        Err(e) => return update(status, |s| s.state = format!("simulator failed: {e}")),
    };
    update(status, |s| s.device = transport.describe());
    let mut link = Link::new(transport);
    let configs: Vec<(ImuId, ImuConfig)> =
        ImuId::all().map(|i| (i, ImuConfig::default())).collect();
    let mut rows: Vec<ImuRow> = ImuId::all()
        .map(|i| ImuRow {
            id: i.raw(),
            location: i.label(),
            ..ImuRow::default()
        })
        .collect();
    let mut stream_time_s = 0.0f64;
    let on = |item: LinkItem<'_>, rows: &mut Vec<ImuRow>, stream_time_s: &mut f64| match item {
        LinkItem::Decoded(Decoded::Message(DeviceMessage::ImuData(d))) => {
            let r = &mut rows[d.imu.index()];
            r.acc_gyr += d.records.len() as u64;
            r.mag += d.mags.len() as u64;
            *stream_time_s =
                stream_time_s.max((f64::from(d.first_index) + d.records.len() as f64) * 1e-3);
        }
        LinkItem::Decoded(Decoded::Gap(g)) => rows[g.imu.index()].lost += u64::from(g.lost),
        _ => {}
    };
    let started = link
        .handshake(&mut |i| on(i, &mut rows, &mut stream_time_s))
        .and_then(|_| link.configure(&configs, &mut |i| on(i, &mut rows, &mut stream_time_s)))
        .and_then(|()| link.start(&mut |i| on(i, &mut rows, &mut stream_time_s)));
    if let Err(e) = started {
        return update(status, |s| s.state = format!("cannot start streaming: {e}"));
    }
    update(status, |s| s.state = "streaming".into());
    while !stop.load(Ordering::Relaxed) {
        link.poll(READ_TIMEOUT, &mut |i| on(i, &mut rows, &mut stream_time_s));
        let snapshot: Vec<ImuRow> = rows.iter().filter(|r| r.acc_gyr > 0).cloned().collect();
        let t = stream_time_s;
        update(status, |s| {
            s.imus = snapshot;
            s.stream_time_s = t;
        });
    }
}
