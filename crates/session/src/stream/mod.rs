//! Real-time output for closed-loop use (e.g. an FES controller): every live joint-angle sample, and
//! optionally the segment quaternions, sent as one UDP datagram, in OSC 1.0 (`rosc`) or a documented
//! little-endian binary layout (docs/STREAM.md). Sending never blocks the caller: the socket is
//! non-blocking and a datagram the OS cannot take is counted as dropped, not retried.

pub mod lsl;

use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};

use glam::DQuat;

use handmocap_core::anatomy::{Joint, PerSegment};
use handmocap_core::pipeline::LiveAngleSample;

/// OSC address of the angle message.
pub const OSC_ADDRESS: &str = "/handmocap/angles";
/// First four bytes of a binary datagram.
pub const BINARY_MAGIC: [u8; 4] = *b"HMA1";
/// Bit 0 of the binary flags: quaternions follow the angles.
pub const FLAG_QUATERNIONS: u16 = 1;

/// Wire format of the stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StreamFormat {
    Osc,
    Binary,
}

/// Where and how to stream, parsed from `udp://HOST:PORT[?format=osc|binary][&quaternions=1]`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct StreamTarget {
    pub addr: SocketAddr,
    pub format: StreamFormat,
    pub quaternions: bool,
}

/// A stream target that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum StreamError {
    #[error("stream target '{0}': expected udp://HOST:PORT[?format=osc|binary][&quaternions=1]")]
    BadTarget(String),
    #[error(
        "stream target '{target}': cannot resolve the address: {}",
        crate::words::io_words(source)
    )]
    Resolve {
        target: String,
        source: std::io::Error,
    },
    #[error("stream to {addr}: {}", crate::words::io_words(source))]
    Socket {
        addr: SocketAddr,
        source: std::io::Error,
    },
}

impl StreamTarget {
    pub fn parse(text: &str) -> Result<StreamTarget, StreamError> {
        let bad = || StreamError::BadTarget(text.to_owned());
        let rest = text.strip_prefix("udp://").ok_or_else(bad)?;
        let (host_port, query) = rest.split_once('?').unwrap_or((rest, ""));
        let (mut format, mut quaternions) = (StreamFormat::Osc, false);
        for kv in query.split('&').filter(|s| !s.is_empty()) {
            match kv.split_once('=') {
                Some(("format", "osc")) => format = StreamFormat::Osc,
                Some(("format", "binary")) => format = StreamFormat::Binary,
                Some(("quaternions", "1" | "true")) => quaternions = true,
                Some(("quaternions", "0" | "false")) => quaternions = false,
                _ => return Err(bad()),
            }
        }
        if !host_port.contains(':') {
            return Err(bad());
        }
        let addr = host_port
            .to_socket_addrs()
            .map_err(|source| StreamError::Resolve {
                target: text.to_owned(),
                source,
            })?
            .next()
            .ok_or_else(bad)?;
        Ok(StreamTarget {
            addr,
            format,
            quaternions,
        })
    }
}

/// Counts of what the streamer did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StreamCounts {
    pub sent: u64,
    /// Datagrams the OS would not take at once (full buffer, no route): dropped, never queued.
    pub dropped: u64,
}

/// Sends live samples to one target.
#[derive(Debug)]
pub struct AngleStreamer {
    socket: UdpSocket,
    target: StreamTarget,
    seq: u32,
    buf: Vec<u8>,
    counts: StreamCounts,
}

impl AngleStreamer {
    pub fn new(target: StreamTarget) -> Result<AngleStreamer, StreamError> {
        let local: SocketAddr = if target.addr.is_ipv4() {
            SocketAddr::from(([0, 0, 0, 0], 0))
        } else {
            SocketAddr::from(([0u16; 8], 0))
        };
        let socket_err = |source| StreamError::Socket {
            addr: target.addr,
            source,
        };
        let socket = UdpSocket::bind(local).map_err(socket_err)?;
        socket.set_nonblocking(true).map_err(socket_err)?;
        Ok(AngleStreamer {
            socket,
            target,
            seq: 0,
            buf: Vec::with_capacity(1024),
            counts: StreamCounts::default(),
        })
    }

    pub fn target(&self) -> &StreamTarget {
        &self.target
    }

    pub fn counts(&self) -> StreamCounts {
        self.counts
    }

    /// Encodes and sends one sample; `t_dev_us` is the device timestamp of the frame it came from.
    pub fn send(&mut self, sample: &LiveAngleSample, t_dev_us: u64) {
        let quats = self
            .target
            .quaternions
            .then_some(&sample.world_from_segment);
        match self.target.format {
            StreamFormat::Osc => encode_osc(sample, t_dev_us, quats, &mut self.buf),
            StreamFormat::Binary => encode_binary(sample, t_dev_us, self.seq, quats, &mut self.buf),
        }
        self.seq = self.seq.wrapping_add(1);
        match self.socket.send_to(&self.buf, self.target.addr) {
            Ok(_) => self.counts.sent += 1,
            Err(_) => self.counts.dropped += 1,
        }
    }
}

/// The 48 angle values in degrees (flexion, adduction, rotation per joint in `Joint::all()` order);
/// `None` where not measured.
fn angle_values(sample: &LiveAngleSample) -> impl Iterator<Item = Option<f32>> + '_ {
    Joint::all().flat_map(move |j| {
        let a = sample.angles.get(j);
        (0..3).map(move |d| a.map(|a| a[d].to_degrees() as f32))
    })
}

/// OSC: one message `/handmocap/angles` with arguments `h` device time (µs), `d` stream time (s), `i`
/// base-unit sample index, then 48 angles as `f` or `N` (nil, not measured), then with quaternions
/// 17 × (w, x, y, z) as `f` or `N`.
pub fn encode_osc(
    sample: &LiveAngleSample,
    t_dev_us: u64,
    quats: Option<&PerSegment<Option<DQuat>>>,
    buf: &mut Vec<u8>,
) {
    use rosc::{OscMessage, OscPacket, OscType};
    let mut args = Vec::with_capacity(3 + 48 + 68);
    args.push(OscType::Long(i64::try_from(t_dev_us).unwrap_or(i64::MAX)));
    args.push(OscType::Double(sample.t_s));
    args.push(OscType::Int(
        i32::try_from(sample.hand_index).unwrap_or(i32::MAX),
    ));
    args.extend(angle_values(sample).map(|v| v.map_or(OscType::Nil, OscType::Float)));
    if let Some(q) = quats {
        for s in q.values() {
            match s {
                Some(q) => args.extend([q.w, q.x, q.y, q.z].map(|v| OscType::Float(v as f32))),
                None => args.extend([OscType::Nil, OscType::Nil, OscType::Nil, OscType::Nil]),
            }
        }
    }
    let packet = OscPacket::Message(OscMessage {
        addr: OSC_ADDRESS.to_owned(),
        args,
    });
    buf.clear();
    // Encoding a message of plain numbers cannot fail; an empty datagram is never sent then.
    if let Ok(bytes) = rosc::encoder::encode(&packet) {
        buf.extend_from_slice(&bytes);
    }
}

/// Binary, little-endian: magic `HMA1`, u32 sequence number, u64 device time (µs), f64 stream time (s),
/// u32 base-unit sample index, u16 flags, u16 joint count (16), 48 × f32 angles (NaN = not measured),
/// then with flag bit 0: 17 × 4 × f32 quaternions (w, x, y, z; NaN = no sensor).
pub fn encode_binary(
    sample: &LiveAngleSample,
    t_dev_us: u64,
    seq: u32,
    quats: Option<&PerSegment<Option<DQuat>>>,
    buf: &mut Vec<u8>,
) {
    buf.clear();
    buf.extend_from_slice(&BINARY_MAGIC);
    buf.extend_from_slice(&seq.to_le_bytes());
    buf.extend_from_slice(&t_dev_us.to_le_bytes());
    buf.extend_from_slice(&sample.t_s.to_le_bytes());
    buf.extend_from_slice(&sample.hand_index.to_le_bytes());
    let flags = if quats.is_some() { FLAG_QUATERNIONS } else { 0 };
    buf.extend_from_slice(&flags.to_le_bytes());
    buf.extend_from_slice(&(Joint::COUNT as u16).to_le_bytes());
    for v in angle_values(sample) {
        buf.extend_from_slice(&v.unwrap_or(f32::NAN).to_le_bytes());
    }
    if let Some(q) = quats {
        for s in q.values() {
            let v = s.map_or([f32::NAN; 4], |q| [q.w, q.x, q.y, q.z].map(|v| v as f32));
            for x in v {
                buf.extend_from_slice(&x.to_le_bytes());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn targets_parse_and_bad_ones_say_what_is_expected() {
        let t = StreamTarget::parse("udp://127.0.0.1:9000?format=binary&quaternions=1").unwrap();
        assert_eq!(t.addr, "127.0.0.1:9000".parse().unwrap());
        assert_eq!((t.format, t.quaternions), (StreamFormat::Binary, true));
        let t = StreamTarget::parse("udp://localhost:7000").unwrap();
        assert_eq!((t.addr.port(), t.format), (7000, StreamFormat::Osc));
        for bad in [
            "tcp://a:1",
            "udp://nohost",
            "udp://127.0.0.1:9000?format=xml",
        ] {
            let e = StreamTarget::parse(bad).unwrap_err().to_string();
            assert!(e.contains(bad) && e.contains("udp://HOST:PORT"), "{e}");
        }
    }
}
