//! Throughput of the link layer: the stream decoder in MB/s (compare with the ≈1.2 MB/s USB full-speed
//! bulk limit), the simulated base unit in simulated seconds per second (× real time), and the whole
//! per-sample path (decode → SI → fusion) for 17 IMUs at 1 kHz (× real time on one core), and the
//! whole live chain with joint angles and the joint heading filter at the live view's 100 Hz.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use criterion::{Criterion, Throughput, criterion_group, criterion_main};

use handmocap_core::anatomy::{HandModel, SensorLayout};
use handmocap_core::fusion::FilterParams;
use handmocap_core::kinematics::MountingEstimate;
use handmocap_core::pipeline::{LiveAngles, LiveAnglesOptions, LiveChain, Pipeline};
use handmocap_protocol::{ImuConfig, ImuId, StreamDecoder};
use handmocap_session::device::link::{Link, LinkItem};
use handmocap_session::device::sim::{Pacing, Realism, SimConfig, SimTransport, received_bytes};
use handmocap_session::device::{READ_TIMEOUT, Transport};

fn decoder(c: &mut Criterion) {
    let bytes = received_bytes(&SimConfig::default(), ImuConfig::default(), 2.0).unwrap();
    let mut g = c.benchmark_group("decoder");
    g.throughput(Throughput::Bytes(bytes.len() as u64));
    g.bench_function("17 IMUs at 1 kHz, 4 KiB reads", |b| {
        b.iter(|| {
            let mut d = StreamDecoder::new();
            let mut n = 0usize;
            for chunk in bytes.chunks(4096) {
                d.push(chunk);
                while let Some(item) = d.next_item() {
                    n += std::hint::black_box(&item).is_message() as usize;
                }
            }
            n
        })
    });
    g.finish();
}

trait IsMessage {
    fn is_message(&self) -> bool;
}

impl IsMessage for handmocap_protocol::Decoded {
    fn is_message(&self) -> bool {
        matches!(self, handmocap_protocol::Decoded::Message(_))
    }
}

fn simulator(c: &mut Criterion) {
    let mut g = c.benchmark_group("simulator");
    g.sample_size(10);
    // Elements are simulated milliseconds: elements/s ÷ 1000 is the speed as a multiple of real time.
    g.throughput(Throughput::Elements(1000));
    // The realism levels side by side: `typical` (the default) must stay within 2× of `ideal`.
    for level in [Realism::Ideal, Realism::Typical] {
        let config = SimConfig {
            realism_level: level,
            ..SimConfig::default()
        };
        g.bench_function(
            format!(
                "17 IMUs at 1 kHz, 1 simulated second, mixed scenario, {} realism",
                level.name()
            ),
            |b| {
                b.iter_batched(
                    || started_link(&config),
                    |mut link| {
                        let mut bytes = 0usize;
                        let start_s = link.transport().device_time_s().unwrap_or(0.0);
                        while link.transport().device_time_s().unwrap_or(f64::INFINITY) - start_s
                            < 1.0
                        {
                            link.poll(READ_TIMEOUT, &mut |i| {
                                if let LinkItem::Received(b) = i {
                                    bytes += b.len();
                                }
                            });
                        }
                        bytes
                    },
                    criterion::BatchSize::LargeInput,
                )
            },
        );
    }
    g.finish();
}

/// A link to the simulated unit, configured and streaming.
fn started_link(config: &SimConfig) -> Link<SimTransport> {
    let mut link = Link::new(SimTransport::new(config, Pacing::AsFastAsPossible).unwrap());
    let configs: Vec<(ImuId, ImuConfig)> =
        ImuId::all().map(|i| (i, ImuConfig::default())).collect();
    link.handshake(&mut |_| {}).unwrap();
    link.configure(&configs, &mut |_| {}).unwrap();
    link.start(&mut |_| {}).unwrap();
    link
}

fn whole_path(c: &mut Criterion) {
    // One simulated second of all 17 IMUs: decode, convert to SI with calibration, run every filter.
    let bytes = received_bytes(&SimConfig::default(), ImuConfig::default(), 1.0).unwrap();
    let configs: Vec<(ImuId, ImuConfig)> =
        ImuId::all().map(|i| (i, ImuConfig::default())).collect();
    let mut g = c.benchmark_group("whole path");
    g.sample_size(20);
    // Elements are simulated milliseconds: elements/s ÷ 1000 is the speed as a multiple of real time.
    g.throughput(Throughput::Elements(1000));
    g.bench_function("decode + SI + fusion, 17 IMUs at 1 kHz, one core", |b| {
        b.iter(|| {
            let mut pipeline = Pipeline::new(&configs, &[], &FilterParams::default()).unwrap();
            let mut d = StreamDecoder::new();
            let mut n = 0usize;
            for chunk in bytes.chunks(4096) {
                d.push(chunk);
                while let Some(item) = d.next_item() {
                    pipeline.push(&item, &mut |u| n += u.index as usize & 1);
                }
            }
            n
        })
    });
    g.finish();
}

fn live_chain(c: &mut Criterion) {
    // The same simulated second through everything the live view runs: the orientation filters,
    // then at 100 Hz the mounting, the joint heading filter (constraints of all 16 joints and the
    // field check of all 17 sensors) and eqs. 1-5.
    let bytes = received_bytes(&SimConfig::default(), ImuConfig::default(), 1.0).unwrap();
    let configs: Vec<(ImuId, ImuConfig)> =
        ImuId::all().map(|i| (i, ImuConfig::default())).collect();
    let mut g = c.benchmark_group("live chain");
    g.sample_size(20);
    g.throughput(Throughput::Elements(1000));
    g.bench_function(
        "decode + SI + fusion + heading filter + angles, 17 IMUs at 1 kHz, one core",
        |b| {
            b.iter(|| {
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
                let mut d = StreamDecoder::new();
                let mut n = 0usize;
                for chunk in bytes.chunks(4096) {
                    d.push(chunk);
                    while let Some(item) = d.next_item() {
                        chain.push(&item, &mut |s, _| n += s.heading.iter().count());
                    }
                }
                assert!(n >= 90, "{n} angle samples with a heading confidence");
                n
            })
        },
    );
    g.finish();
}

criterion_group!(benches, decoder, simulator, whole_path, live_chain);
criterion_main!(benches);
