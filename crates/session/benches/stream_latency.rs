//! Latency of the real-time output: from the moment a 4 KiB transfer of base-unit bytes is handed to
//! the decoder (and, separately, from the moment the frame carrying the sample is decoded) to the UDP
//! datagram with that sample's joint angles having been sent, for 17 IMUs at 1 kHz and a 100 Hz
//! angle stream to a loopback receiver. Reports p50/p99/max over 20 s of simulated `mixed` motion.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::net::UdpSocket;
use std::time::{Duration, Instant};

use handmocap_core::anatomy::{HandModel, SensorLayout};
use handmocap_core::fusion::FilterParams;
use handmocap_core::kinematics::MountingEstimate;
use handmocap_core::pipeline::{LiveAngles, LiveAnglesOptions, LiveChain, Pipeline};
use handmocap_protocol::{ImuConfig, ImuId, StreamDecoder};
use handmocap_session::device::sim::{SimConfig, received_bytes};
use handmocap_session::stream::{AngleStreamer, StreamTarget};

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    let k = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[k.min(sorted.len() - 1)]
}

fn main() {
    // `cargo bench` passes `--bench`; `cargo test --all-targets` runs this too, then 2 s are enough to
    // show it works.
    let seconds = if std::env::args().any(|a| a == "--bench") {
        20.0
    } else {
        2.0
    };
    let bytes = received_bytes(&SimConfig::default(), ImuConfig::default(), seconds).unwrap();
    let receiver = UdpSocket::bind("127.0.0.1:0").unwrap();
    let port = receiver.local_addr().unwrap().port();
    let drain = std::thread::spawn(move || {
        receiver
            .set_read_timeout(Some(Duration::from_millis(500)))
            .unwrap();
        let mut buf = [0u8; 2048];
        let mut n = 0u64;
        while receiver.recv(&mut buf).is_ok() {
            n += 1;
        }
        n
    });
    for format in ["osc", "binary"] {
        let configs: Vec<(ImuId, ImuConfig)> =
            ImuId::all().map(|i| (i, ImuConfig::default())).collect();
        let target = StreamTarget::parse(&format!(
            "udp://127.0.0.1:{port}?format={format}&quaternions=1"
        ))
        .unwrap();
        let mut streamer = AngleStreamer::new(target).unwrap();
        let mut chain = LiveChain {
            pipeline: Pipeline::new(&configs, &[], &FilterParams::default()).unwrap(),
            angles: LiveAngles::new(
                &SimConfig::default().strip_fingers,
                HandModel::average().unwrap(),
                MountingEstimate::nominal(&SensorLayout::nominal().unwrap()),
                LiveAnglesOptions {
                    heading_constraints: true,
                    hand_acc_gyr_rate_hz: 1000.0,
                    output_rate_hz: 100.0,
                },
            ),
        };
        let mut decoder = StreamDecoder::new();
        let (mut from_transfer, mut from_frame) = (Vec::new(), Vec::new());
        for chunk in bytes.chunks(4096) {
            let transfer_at = Instant::now();
            decoder.push(chunk);
            while let Some(item) = decoder.next_item() {
                let frame_at = Instant::now();
                chain.push(&item, &mut |s, t_dev_us| {
                    streamer.send(s, t_dev_us);
                    from_transfer.push(transfer_at.elapsed());
                    from_frame.push(frame_at.elapsed());
                });
            }
        }
        for (what, v) in [
            ("transfer received", &mut from_transfer),
            ("frame decoded", &mut from_frame),
        ] {
            v.sort();
            println!(
                "stream latency ({format}, with quaternions), from {what} to datagram sent: \
                 p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms over {} samples",
                percentile(v, 0.5).as_secs_f64() * 1e3,
                percentile(v, 0.99).as_secs_f64() * 1e3,
                v.last().unwrap().as_secs_f64() * 1e3,
                v.len()
            );
        }
        let c = streamer.counts();
        println!("  {} datagrams sent, {} dropped", c.sent, c.dropped);
    }
    println!("receiver got {} datagrams", drain.join().unwrap());
}
