//! Structure-aware mutation fuzzing of everything that parses untrusted bytes: the stream decoder (device
//! data), the device-side command parser, the raw-log reader and `session.json` parsing (files). Inputs
//! are real simulator bytes and real session files, mutated (bit flips, byte runs, splices, truncation,
//! extreme length fields) with a seeded generator, so a failure is reproducible from its iteration number.
//!
//! `HANDMOCAP_FUZZ_ITERS` sets the number of inputs per target. Without it the slow tier
//! (`HANDMOCAP_FULL_TESTS=1`, CI) runs 1,000,000 for the decoder and the raw-log reader and 200,000 for
//! the others, and the fast tier at most 10,000 per target. A hang shows up as the test never
//! finishing; every target checks that its output is bounded by its input.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::Cursor;

use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use handmocap_protocol::frame::{FrameParser, ParsedFrame};
use handmocap_protocol::{Command, Decoded, ImuConfig, ImuId, StreamDecoder};
use handmocap_session::device::sim::{SimConfig, received_bytes};
use handmocap_session::recording::SessionMeta;
use handmocap_session::recording::raw_log::{RawLogReader, RawLogWriter, RecordKind};

/// Inputs per target: `HANDMOCAP_FUZZ_ITERS`, else `full` in the slow tier, else at most 10,000.
fn iterations(full: u64) -> u64 {
    const FAST_TIER: u64 = 10_000;
    std::env::var("HANDMOCAP_FUZZ_ITERS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(if crate::common::full_tier() {
            full
        } else {
            full.min(FAST_TIER)
        })
}

/// About 0.3 s of a real stream (17 IMUs) including the handshake.
fn real_stream() -> Vec<u8> {
    received_bytes(&SimConfig::default(), ImuConfig::default(), 0.3).unwrap()
}

fn mutate(rng: &mut Xoshiro256PlusPlus, corpus: &[u8], max_len: usize) -> Vec<u8> {
    let start = rng.random_range(0..corpus.len());
    let len = rng.random_range(1..=max_len).min(corpus.len() - start);
    let mut v = corpus[start..start + len].to_vec();
    for _ in 0..rng.random_range(0..6) {
        if v.is_empty() {
            v.push(rng.random());
        }
        let at = rng.random_range(0..v.len());
        match rng.random_range(0..7) {
            0 => v[at] ^= 1 << rng.random_range(0..8),
            1 => v[at] = rng.random(),
            2 => {
                let n = rng.random_range(1..32);
                for _ in 0..n {
                    v.insert(at, rng.random());
                }
            }
            3 => {
                let end = (at + rng.random_range(1..64)).min(v.len());
                v.drain(at..end);
            }
            4 => {
                // Splice another piece of real stream in.
                let s = rng.random_range(0..corpus.len());
                let e = (s + rng.random_range(1..256)).min(corpus.len());
                let piece = corpus[s..e].to_vec();
                v.splice(at..at, piece);
            }
            5 => {
                // Extreme little-endian u16/u32 values where length fields live.
                let extreme = [0u8, 0xFF, 0x7F, 0x80][rng.random_range(0..4)];
                for b in v.iter_mut().skip(at).take(4) {
                    *b = extreme;
                }
            }
            _ => v.truncate(at),
        }
    }
    v
}

#[test]
fn the_stream_decoder_survives_a_million_mutated_streams() {
    let corpus = real_stream();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    let mut frames = 0u64;
    let mut rejected = 0u64;
    let n = iterations(1_000_000);
    for _ in 0..n {
        let input = mutate(&mut rng, &corpus, 1500);
        let mut d = StreamDecoder::new();
        let mut items = 0usize;
        let mut rest = &input[..];
        while !rest.is_empty() {
            let k = rng.random_range(1..=rest.len().min(600));
            d.push(&rest[..k]);
            rest = &rest[k..];
            if rng.random_range(0..50) == 0 {
                d.link_reset();
            }
            while let Some(item) = d.next_item() {
                items += 1;
                match item {
                    Decoded::Message(_) => frames += 1,
                    Decoded::Rejected(_) => rejected += 1,
                    _ => {}
                }
            }
        }
        d.finish();
        while d.next_item().is_some() {
            items += 1;
        }
        // Each frame yields at most one message plus 3 gaps per IMU for a stream stop; garbage at
        // most one rejection per byte.
        assert!(items <= input.len() + 3 * ImuId::COUNT * (input.len() / 10 + 1));
    }
    assert!(
        frames > n / 4,
        "mutations too destructive: {frames} frames in {n} inputs"
    );
    assert!(
        rejected > n / 4,
        "mutations too gentle: {rejected} rejections"
    );
}

#[test]
fn the_device_command_parser_survives_random_and_mutated_commands() {
    let mut corpus = Vec::new();
    Command::GetInfo.encode(1, &mut corpus);
    Command::Configure {
        imu: ImuId::BASE,
        config: ImuConfig::default(),
    }
    .encode(2, &mut corpus);
    Command::SetPortPower { port: 3, on: true }.encode(3, &mut corpus);
    Command::WriteCalibration {
        slot: handmocap_protocol::UnitSlot::Port(1),
        imus: handmocap_protocol::ImuCalibrations::from_slice(
            &[handmocap_protocol::ImuCalibration::IDENTITY; 3],
        )
        .unwrap(),
    }
    .encode(4, &mut corpus);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2);
    let mut parsed = 0u64;
    for _ in 0..iterations(200_000) {
        let input = mutate(&mut rng, &corpus, 600);
        let mut p = FrameParser::new();
        p.push(&input);
        while let Some(item) = p.next_frame() {
            if let ParsedFrame::Frame { kind, payload, .. } = item
                && Command::parse(kind, payload).is_ok()
            {
                parsed += 1;
            }
        }
    }
    assert!(parsed > 0);
}

fn real_raw_log() -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("raw.hmlog");
    let mut w = RawLogWriter::create(&path).unwrap();
    let stream = real_stream();
    w.append(
        RecordKind::Meta,
        serde_json::to_string(&SessionMeta::default())
            .unwrap()
            .as_bytes(),
    )
    .unwrap();
    for chunk in stream.chunks(700).take(6) {
        w.append(RecordKind::Rx, chunk).unwrap();
    }
    w.append(RecordKind::LinkLost, b"unplugged").unwrap();
    w.append(RecordKind::Marker, br#"{"label":"fist"}"#)
        .unwrap();
    w.append(RecordKind::End, &[]).unwrap();
    w.sync().unwrap();
    std::fs::read(&path).unwrap()
}

#[test]
fn the_raw_log_reader_survives_a_million_mutated_logs() {
    let corpus = real_raw_log();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
    let mut complete = 0u64;
    for _ in 0..iterations(1_000_000) {
        let mut input = mutate(&mut rng, &corpus[12..], 900);
        // Keep the header most of the time so the record parser gets exercised.
        if rng.random_range(0..8) != 0 {
            let mut with_header = corpus[..12].to_vec();
            with_header.append(&mut input);
            input = with_header;
        }
        let len = input.len();
        let Ok(mut r) = RawLogReader::new(Cursor::new(input)) else {
            continue;
        };
        let mut records = 0usize;
        let mut ok = true;
        while let Some(rec) = r.next_record() {
            records += 1;
            if rec.is_err() {
                ok = false;
            }
            // Each damaged range is followed by a record or the end.
            assert!(records <= 2 * (len / 17) + 2);
        }
        complete += u64::from(ok);
        assert!(r.offset() <= len as u64);
    }
    assert!(complete > 0);
}

#[test]
fn session_json_parsing_survives_mutated_files() {
    let corpus = serde_json::to_vec_pretty(&SessionMeta::default()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(4);
    let mut accepted = 0u64;
    let n = iterations(200_000);
    for i in 0..n {
        let mut input = corpus.clone();
        for _ in 0..rng.random_range(1..4) {
            let at = rng.random_range(0..input.len());
            input[at] = rng.random();
        }
        if i % 1000 == 0 {
            // The whole path through the file system, now and then.
            std::fs::write(dir.path().join("session.json"), &input).unwrap();
            let _ = SessionMeta::read(dir.path());
        }
        if serde_json::from_slice::<SessionMeta>(&input).is_ok() {
            accepted += 1;
        }
    }
    assert!(accepted < n);
}

/// A raw log of a real stream in many records, with the records as written (kind, host time, payload).
type Written = (RecordKind, u64, Vec<u8>);

fn many_record_log() -> (Vec<u8>, Vec<Written>) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("raw.hmlog");
    let mut w = RawLogWriter::create(&path).unwrap();
    let stream = real_stream();
    w.append(RecordKind::Meta, b"{}").unwrap();
    for (k, chunk) in stream.chunks(509).enumerate() {
        w.append(RecordKind::Rx, chunk).unwrap();
        if k % 40 == 39 {
            w.append(RecordKind::Marker, br#"{"label":"m"}"#).unwrap();
        }
    }
    w.append(RecordKind::End, &[]).unwrap();
    w.sync().unwrap();
    drop(w);
    let bytes = std::fs::read(&path).unwrap();
    let mut r = RawLogReader::new(Cursor::new(bytes.clone())).unwrap();
    let records = std::iter::from_fn(|| r.next_record())
        .map(|x| {
            let x = x.unwrap();
            (x.kind, x.host_t_us, x.payload)
        })
        .collect();
    (bytes, records)
}

#[test]
fn the_raw_log_reader_reads_every_intact_record_around_random_damage() {
    let (clean, records) = many_record_log();
    assert!(records.len() > 100, "{} records", records.len());
    // Where each record lies in the clean file.
    let mut spans = Vec::new();
    let mut at = 12usize;
    for (_, _, payload) in &records {
        spans.push(at..at + 17 + payload.len());
        at += 17 + payload.len();
    }
    assert_eq!(at, clean.len());
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
    let n = iterations(1_000_000) / 500;
    let mut skipped_ranges = 0u64;
    for i in 0..n {
        let mut bytes = clean.clone();
        // One to three damages (overwritten bytes, a cut-out stretch, inserted junk, a cut-off tail) at
        // positions of the clean file, applied from the end so that each position is still where it
        // was; each stays short of the next one. `hit` holds the clean bytes each one damages.
        let mut at: Vec<usize> = (0..rng.random_range(1..=3))
            .map(|_| rng.random_range(12..clean.len()))
            .collect();
        at.sort_unstable();
        at.dedup();
        let mut hit: Vec<std::ops::Range<usize>> = Vec::new();
        let mut limit = clean.len();
        for &p in at.iter().rev() {
            let room = limit - p;
            match rng.random_range(0..4) {
                0 => {
                    let len = rng.random_range(1..=64).min(room);
                    for b in &mut bytes[p..p + len] {
                        *b = rng.random();
                    }
                    hit.push(p..p + len);
                }
                1 => {
                    let len = rng.random_range(1..=3000).min(room);
                    bytes.drain(p..p + len);
                    hit.push(p..p + len);
                }
                2 => {
                    let junk: Vec<u8> = (0..rng.random_range(1..=2000))
                        .map(|_| rng.random())
                        .collect();
                    bytes.splice(p..p, junk);
                    // Junk between two bytes of a record damages that record (or none, at a boundary).
                    hit.push(p..p + 1);
                    hit.push(p.saturating_sub(1)..p);
                }
                _ => {
                    bytes.truncate(p);
                    hit.push(p..clean.len());
                }
            }
            limit = p;
        }
        let intact: Vec<&Written> = records
            .iter()
            .zip(&spans)
            .filter(|(_, span)| {
                hit.iter()
                    .all(|h| h.end <= span.start || h.start >= span.end)
            })
            .map(|(r, _)| r)
            .collect();
        let mut r = RawLogReader::new(Cursor::new(bytes)).unwrap();
        let mut read = Vec::new();
        while let Some(item) = r.next_record() {
            match item {
                Ok(rec) => read.push((rec.kind, rec.host_t_us, rec.payload)),
                Err(_) => skipped_ranges += 1,
            }
        }
        // Every record the damage did not touch is read, in order, and nothing else.
        let read_refs: Vec<&Written> = read.iter().filter(|x| records.contains(x)).collect();
        assert_eq!(
            read.len(),
            read_refs.len(),
            "iteration {i}: a record that was never written"
        );
        let mut next = read_refs.iter();
        for want in &intact {
            assert!(
                next.any(|got| got == want),
                "iteration {i}: intact record at t {} µs not read",
                want.1
            );
        }
    }
    assert!(
        skipped_ranges >= n,
        "{skipped_ranges} damaged ranges in {n} logs"
    );
}

/// The firmware core, on the simulated board, fed mutated command streams while it streams: it never
/// panics, everything it sends is well-formed frames, and it answers every command frame it receives.
#[test]
fn the_firmware_core_answers_every_mutated_command_and_sends_only_whole_frames() {
    use handmocap_protocol::DeviceMessage;
    use handmocap_session::device::sim::SimBaseUnit;
    let mut corpus = Vec::new();
    for (token, cmd) in [
        Command::StartStream,
        Command::Configure {
            imu: ImuId::BASE,
            config: ImuConfig {
                rate_divider: 3,
                ..ImuConfig::default()
            },
        },
        Command::SetPortPower { port: 1, on: false },
        Command::SetPortPower { port: 1, on: true },
        Command::WriteCalibration {
            slot: handmocap_protocol::UnitSlot::Port(1),
            imus: handmocap_protocol::ImuCalibrations::from_slice(
                &[handmocap_protocol::ImuCalibration::IDENTITY; 3],
            )
            .unwrap(),
        },
        Command::GetInfo,
        Command::StopStream,
    ]
    .into_iter()
    .enumerate()
    {
        cmd.encode(token as u8, &mut corpus);
    }
    let config = SimConfig::default().with_strips(&[
        handmocap_core::anatomy::Finger::Thumb,
        handmocap_core::anatomy::Finger::Index,
    ]);
    let mut unit = SimBaseUnit::new(&config).unwrap();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
    let (mut commands, mut acks) = (0u64, 0u64);
    // The unit's own parser keeps a frame cut at the end of one input for the next: so does this one.
    let mut to_unit = FrameParser::new();
    let mut from_unit = FrameParser::new();
    let mut out = Vec::new();
    let mut streamed_ticks = 0u64;
    for i in 0..iterations(3_000) {
        let mut input = mutate(&mut rng, &corpus, 400);
        if i % 8 == 0 {
            // Keep it streaming most of the time, so commands meet a unit that is busy.
            Command::StartStream.encode(99, &mut input);
        }
        to_unit.push(&input);
        while let Some(item) = to_unit.next_frame() {
            if let ParsedFrame::Frame { .. } = item {
                commands += 1;
            }
        }
        unit.receive(&input);
        for _ in 0..rng.random_range(0..30) {
            unit.tick();
            streamed_ticks += u64::from(unit.stream_time_s().is_some());
        }
        out.clear();
        unit.take_tx(usize::MAX, &mut out, &mut |_| false);
        from_unit.push(&out);
        while let Some(item) = from_unit.next_frame() {
            match item {
                ParsedFrame::Frame { kind, payload, .. } => {
                    let msg = DeviceMessage::parse(kind, payload);
                    assert!(
                        msg.is_ok(),
                        "the unit sent a frame that does not parse: {msg:?}"
                    );
                    // GetInfo is answered by DeviceInfo, every other command by an Ack.
                    if let Ok(DeviceMessage::Ack { .. } | DeviceMessage::DeviceInfo { .. }) = msg {
                        acks += 1;
                    }
                }
                ParsedFrame::Skipped { .. } => panic!("the unit sent bytes that are not frames"),
            }
        }
    }
    println!(
        "{commands} command frames in mutated input, {acks} answered; {streamed_ticks} ticks streaming"
    );
    assert!(
        commands > 1000 && streamed_ticks > 10_000,
        "{streamed_ticks}"
    );
    assert_eq!(acks, commands, "every command frame is answered");
}
