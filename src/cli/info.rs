//! `handmocap info SESSION_DIR [--json]`: a session's duration, samples per sensor and gaps.

use std::path::PathBuf;

use handmocap_session::recording::session::SessionSource;
use handmocap_session::recording::{SessionSummary, summarize};

#[derive(Debug, clap::Args)]
pub struct InfoArgs {
    /// The session directory (containing session.json and raw.hmlog).
    pub session: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: &InfoArgs) -> anyhow::Result<()> {
    let s = summarize(&args.session)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&s)?);
        return Ok(());
    }
    println!("session    {}", args.session.display());
    print_source(&s);
    print_imus(&s);
    print_gaps(&s);
    print_full_scale(&s);
    print_stream_breaks(&s);
    print_damage(&s);
    Ok(())
}

/// Where the session came from (the simulator or a USB base unit), the device, the duration and
/// whether the log was closed cleanly.
fn print_source(s: &SessionSummary) {
    match &s.meta.source {
        Some(SessionSource::Sim { config }) => println!(
            "source     simulated base unit (scenario {}, seed {})",
            config.scenario.name(),
            config.seed
        ),
        Some(SessionSource::Usb { serial }) => {
            println!(
                "source     USB base unit {}",
                serial.as_deref().unwrap_or("(first found)")
            )
        }
        Some(SessionSource::Import(i)) => print_import(i),
        None => println!("source     unknown"),
    }
    if let Some(d) = s.meta.device.as_ref().filter(|d| d.serial != "import") {
        println!(
            "device     serial {}, firmware {}",
            d.serial,
            d.firmware_version()
        );
    }
    println!(
        "duration   {:.3} s, closed cleanly: {}",
        s.duration_s,
        if s.closed_cleanly {
            "yes"
        } else {
            "NO (recovered up to the last intact record)"
        }
    );
}

/// An imported session: its files with their checksums, how each sensor was mapped, what changed.
fn print_import(i: &handmocap_session::recording::session::ImportSource) {
    println!("source     imported from {} ({})", i.name, i.format);
    for f in &i.files {
        println!(
            "  file     {} ({} bytes, sha256 {}; copy {})",
            f.path, f.bytes, f.sha256, f.copy
        );
    }
    for m in &i.sensors {
        println!(
            "  sensor   {} -> {} (IMU {}; x {}, z {}; {:.3} Hz stored at {:.3} Hz; {})",
            m.tracked_point,
            m.segment,
            m.imu.raw(),
            m.sensor_x,
            m.sensor_z,
            m.source_rate_hz,
            m.stored_rate_hz,
            if m.magnetometer {
                "with magnetometer"
            } else {
                "no magnetometer"
            }
        );
    }
    for n in &i.notes {
        println!("  note     {n}");
    }
}

/// One line per IMU: location, rate and samples.
fn print_imus(s: &SessionSummary) {
    println!();
    println!(
        "{:>3}  {:<28} {:>8} {:>9} {:>9} {:>9}",
        "IMU", "location", "rate Hz", "acc", "gyr", "mag"
    );
    for i in &s.imus {
        println!(
            "{:>3}  {:<28} {:>8.1} {:>9} {:>9} {:>9}",
            i.id, i.location, i.rate_hz, i.acc_samples, i.gyr_samples, i.mag_samples
        );
    }
    if !s.imus.is_empty() && s.imus.iter().all(|i| i.mag_samples == 0) {
        println!(
            "no magnetometer: joint angles from the reference pose and the joint constraints; the hand's heading drifts"
        );
    }
}

/// The gaps in the data, one line each with its cause.
fn print_gaps(s: &SessionSummary) {
    println!();
    if s.gaps.is_empty() {
        println!("gaps       none");
    } else {
        println!("gaps       {}", s.gaps.len());
        println!(
            "{:>3}  {:<4} {:<20} {:>10} {:>8}",
            "IMU", "sen", "cause", "t_s", "lost"
        );
        for g in &s.gaps {
            println!(
                "{:>3}  {:<4} {:<20} {:>10.3} {:>8}",
                g.imu,
                g.sensor.name(),
                g.cause.name(),
                g.t_s,
                g.lost_samples
            );
        }
    }
}

/// Where a sensor read its full scale: its range was too small for the movement.
fn print_full_scale(s: &SessionSummary) {
    println!();
    if s.full_scale.is_empty() {
        println!("full scale never reached");
        return;
    }
    println!(
        "full scale {} stretches: the movement went beyond the range set (Setup), so the angles \
         there are not measured; after a gyroscope's, the inclination is set afresh once the \
         sensor is still",
        s.full_scale.len()
    );
    println!(
        "{:>3}  {:<28} {:<13} {:>10} {:>10} {:>8}",
        "IMU", "location", "sensor", "from_s", "to_s", "samples"
    );
    for f in &s.full_scale {
        let sensor = match (f.gyroscope, f.accelerometer) {
            (true, true) => "gyr and acc",
            (true, false) => "gyroscope",
            _ => "accelerometer",
        };
        let location = s
            .imus
            .iter()
            .find(|i| i.id == f.imu)
            .map_or("", |i| i.location.as_str());
        println!(
            "{:>3}  {:<28} {:<13} {:>10.3} {:>10.3} {:>8}",
            f.imu, location, sensor, f.from_s, f.to_s, f.samples
        );
    }
}

/// Bytes skipped, stream restarts and link losses.
fn print_stream_breaks(s: &SessionSummary) {
    if s.rejected_bytes > 0 {
        println!(
            "rejected   {} bytes failed their integrity check and were skipped",
            s.rejected_bytes
        );
    }
    if s.stream_epochs.len() > 1 {
        let spans: Vec<String> = s
            .stream_epochs
            .iter()
            .map(|e| format!("{:.3}-{:.3} s", e.start_s.max(0.0), e.end_s))
            .collect();
        let idle: f64 = s
            .stream_epochs
            .windows(2)
            .map(|w| (w[1].start_s - w[0].end_s).max(0.0))
            .sum();
        println!(
            "streams    {} (the stream was restarted): {}; {idle:.3} s without data between them",
            s.stream_epochs.len(),
            spans.join(", ")
        );
    }
    if s.link_losses > 0 {
        println!("link       lost {} time(s), reconnected", s.link_losses);
    }
}

/// The damaged stretches of the raw log and what they cost.
fn print_damage(s: &SessionSummary) {
    if s.damaged_ranges.is_empty() {
        if let Some(d) = &s.damage {
            println!("damage     {d}");
        }
    } else {
        println!(
            "damage     {} stretch(es) of the raw log unreadable; every intact record around them was read",
            s.damaged_ranges.len()
        );
        for d in &s.damaged_ranges {
            let when = match (d.after_s, d.resumed_s) {
                (Some(a), Some(b)) => format!("host time {a:.3}-{b:.3} s"),
                (None, Some(b)) => format!("before host time {b:.3} s"),
                (Some(a), None) => format!("after host time {a:.3} s, to the end"),
                (None, None) => "the whole log".to_owned(),
            };
            println!(
                "           {} bytes at byte {} ({when}): {} ACC/GYR and {} MAG samples lost; {}",
                d.len, d.offset, d.lost_acc_gyr_samples, d.lost_mag_samples, d.reason
            );
        }
    }
}
