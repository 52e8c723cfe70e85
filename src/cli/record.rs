//! `handmocap record`: a headless session from the simulated base unit (`--sim`) or a USB unit (`--usb`),
//! made by the acquisition service the app uses (`acquisition::record_headless`).

use std::path::PathBuf;

use anyhow::{Context, bail};

use handmocap_core::anatomy::{Finger, Side};
use handmocap_protocol::{AccRange, Dlpf, GyrRange, ImuConfig, ImuId};
use handmocap_session::acquisition::{
    CaptureTally, DeviceSetup, HeadlessEnd, HeadlessOutcome, HeadlessRecording, LIVE_ANGLE_RATE_HZ,
    Source, record_headless,
};
use handmocap_session::device::sim::{
    FaultPlan, Pacing, PatientKind, Realism, ScenarioKind, SensorRealism, SimConfig,
};
use handmocap_session::recording::calibration_store::CalibrationStore;
use handmocap_session::recording::session::TRUTH_FILE;
use handmocap_session::recording::{SessionMeta, SessionSource, store};
use handmocap_session::stream::lsl::{ANGLES_NAME, LslOptions, MARKERS_NAME, QUATERNIONS_NAME};

#[derive(Debug, clap::Args)]
pub struct RecordArgs {
    /// Record from the simulated base unit (the default when --usb is not given).
    #[arg(long, conflicts_with = "usb")]
    pub sim: bool,
    /// Record from a USB base unit, optionally the one with this serial number.
    #[arg(long, num_args = 0..=1, default_missing_value = "")]
    pub usb: Option<String>,
    /// Fingers that carry a strip (simulator), comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "thumb,index,middle,ring,little"
    )]
    pub strips: Vec<String>,
    /// Use the forearm sensor (the default).
    #[arg(long, conflicts_with = "no_forearm")]
    pub forearm: bool,
    /// Do not use the forearm sensor.
    #[arg(long)]
    pub no_forearm: bool,
    /// ACC/GYR sample rate in Hz: 1000/(1+n) for n in 0..=255.
    #[arg(long, default_value_t = 1000.0)]
    pub rate: f64,
    /// Accelerometer full scale in g: 2, 4, 8 or 16.
    #[arg(long, default_value_t = 8.0)]
    pub acc_range: f64,
    /// Gyroscope full scale in °/s: 250, 500, 1000 or 2000.
    #[arg(long, default_value_t = 2000.0)]
    pub gyr_range: f64,
    /// Gyroscope low-pass bandwidth in Hz: 184, 92, 41, 20, 10 or 5.
    #[arg(long, default_value_t = 184.0)]
    pub dlpf: f64,
    /// Simulated motion (each is described in the app's Connect screen and docs).
    #[arg(long, default_value = "mixed", value_parser = scenario_parser())]
    pub scenario: ScenarioKind,
    /// Which hand wears the sensors (the simulator mirrors its scenario for a left hand).
    #[arg(long, value_enum, default_value_t = SideArg::Right)]
    pub side: SideArg,
    /// The patient's hand length, wrist crease to middle fingertip, in mm (simulator: the hand it
    /// simulates).
    #[arg(long)]
    pub hand_length_mm: Option<f64>,
    /// The patient's hand breadth across the metacarpal heads, in mm.
    #[arg(long)]
    pub hand_breadth_mm: Option<f64>,
    /// Bring a ferromagnetic object near the hand for the middle third of the scenario.
    #[arg(long)]
    pub disturbance: bool,
    /// How close that object comes to the wrist, cm (implies --disturbance) [default: 8]
    #[arg(long, value_parser = clap::value_parser!(u32).range(2..=50))]
    pub disturbance_cm: Option<u32>,
    /// Who plays an assessment scenario (simulator): healthy, stroke-mild or stroke-moderate
    /// (docs/ASSESSMENT.md, the impairment model).
    #[arg(long, default_value = "healthy", value_parser = patient_parser())]
    pub patient: PatientKind,
    /// A tremor of the simulated patient's fingers at this frequency, Hz (e.g. 6).
    #[arg(long)]
    pub tremor_hz: Option<f64>,
    /// How far the simulated subject departs from the estimator's model: ideal (the model itself,
    /// sensors rigid on the bone), typical or harsh (docs/SIMULATOR.md).
    #[arg(long, default_value = "typical", value_parser = realism_parser())]
    pub realism: Realism,
    /// Simulate ideal sensors (no noise, bias or mounting error).
    #[arg(long)]
    pub ideal_sensors: bool,
    /// Stream seconds to record (default: the scenario's natural length).
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Faults: unplug:<finger>@<t0>-<t1>, usb-drop@<t0>-<t1>, power-cut@<t0>-<t1>, corrupt:<p>,
    /// stall@<t0>-<t1>.
    #[arg(long, default_value = "")]
    pub faults: String,
    /// Random seed of the simulation.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Run the simulator in real time instead of as fast as possible.
    #[arg(long)]
    pub realtime: bool,
    /// Session directory (must not exist or be empty). Default: a new directory in the session store
    /// (`--sessions`), named by start time, pseudonym and task.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The session store (default: `HANDMOCAP_SESSIONS`, else the per-user data directory, on Linux
    /// `$XDG_DATA_HOME/handmocap/sessions`).
    #[arg(long)]
    pub sessions: Option<PathBuf>,
    /// The patient's pseudonym (never a real name).
    #[arg(long)]
    pub pseudonym: Option<String>,
    /// The assessment task, e.g. fist, pinch, free.
    #[arg(long)]
    pub task: Option<String>,
    /// Stream live joint angles while recording: `udp://HOST:PORT[?format=osc|binary][&quaternions=1]`
    /// (docs/STREAM.md).
    #[arg(long)]
    pub stream: Option<String>,
    /// Publish the live joint angles and markers on the Lab Streaming Layer (docs/STREAM.md); the
    /// simulator then runs in real time, as LSL readers expect.
    #[arg(long)]
    pub lsl: bool,
    /// With --lsl, also publish every segment's orientation quaternion.
    #[arg(long, requires = "lsl")]
    pub lsl_quaternions: bool,
    /// With --lsl, wait up to this many seconds for a reader (e.g. LabRecorder) on every stream
    /// before the recording starts.
    #[arg(long, requires = "lsl", default_value_t = 0.0)]
    pub lsl_wait: f64,
    /// Free-text notes stored with the session.
    #[arg(long, default_value = "")]
    pub notes: String,
    /// Calibration store directory (default: `$XDG_CONFIG_HOME/handmocap/calibration`): a
    /// calibration saved there for a unit (`handmocap calibrate`, the app's Setup screen) replaces
    /// the unit's flash contents, as in the app.
    #[arg(long, conflicts_with = "no_store")]
    pub store: Option<PathBuf>,
    /// Use the calibrations the units' flash holds, not the local store's.
    #[arg(long)]
    pub no_store: bool,
}

fn imu_config(args: &RecordArgs) -> anyhow::Result<ImuConfig> {
    let rate_divider = ImuConfig::divider_for_rate(args.rate).context("--rate")?;
    let acc_range = AccRange::from_g(args.acc_range)
        .with_context(|| format!("--acc-range {} g is not one of 2, 4, 8, 16", args.acc_range))?;
    let gyr_range = GyrRange::from_dps(args.gyr_range).with_context(|| {
        format!(
            "--gyr-range {} °/s is not one of 250, 500, 1000, 2000",
            args.gyr_range
        )
    })?;
    let dlpf = Dlpf::ALL
        .into_iter()
        .find(|d| d.gyr_bandwidth_hz() == args.dlpf)
        .with_context(|| {
            format!(
                "--dlpf {} Hz is not one of 184, 92, 41, 20, 10, 5",
                args.dlpf
            )
        })?;
    Ok(ImuConfig {
        enabled: true,
        rate_divider,
        dlpf,
        acc_range,
        gyr_range,
    })
}

/// `--side`: which hand wears the sensors.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SideArg {
    Right,
    Left,
}

/// Parses `--scenario` by the simulator's own names, listing them in `--help` and in errors.
fn scenario_parser() -> impl clap::builder::TypedValueParser<Value = ScenarioKind> {
    use clap::builder::TypedValueParser as _;
    clap::builder::PossibleValuesParser::new(ScenarioKind::ALL.map(|s| s.name())).try_map(
        |name: String| {
            ScenarioKind::from_name(&name).ok_or_else(|| format!("unknown scenario '{name}'"))
        },
    )
}

/// Parses `--patient` by the simulator's own names.
pub fn realism_parser() -> impl clap::builder::TypedValueParser<Value = Realism> {
    use clap::builder::TypedValueParser as _;
    clap::builder::PossibleValuesParser::new(Realism::ALL.map(|r| r.name())).try_map(
        |name: String| Realism::from_name(&name).ok_or_else(|| format!("unknown level '{name}'")),
    )
}

fn patient_parser() -> impl clap::builder::TypedValueParser<Value = PatientKind> {
    use clap::builder::TypedValueParser as _;
    clap::builder::PossibleValuesParser::new(PatientKind::ALL.map(|p| p.name())).try_map(
        |name: String| {
            PatientKind::from_name(&name).ok_or_else(|| format!("unknown patient '{name}'"))
        },
    )
}

pub fn run(args: &RecordArgs) -> anyhow::Result<()> {
    if let Some(p) = &args.pseudonym {
        handmocap_session::recording::store::check_pseudonym(p)
            .map_err(|e| anyhow::anyhow!("--pseudonym '{p}': {e}"))?;
    }
    let config = imu_config(args)?;
    let configs: Vec<(ImuId, ImuConfig)> = ImuId::all().map(|i| (i, config)).collect();
    let scenario = args.scenario;
    let side = match args.side {
        SideArg::Left => Side::Left,
        SideArg::Right => Side::Right,
    };
    let hand = HandSize::of(args)?;
    let sim = match &args.usb {
        Some(_) => None,
        None => Some(sim_config(args, scenario, side, hand)?),
    };
    // An assessment's length depends on who plays it (a slower patient takes longer).
    let seconds = args.seconds.unwrap_or_else(|| {
        sim.as_ref()
            .map_or(scenario.natural_duration_s(), SimConfig::natural_duration_s)
    });
    if !(seconds.is_finite() && seconds > 0.0) {
        bail!("--seconds must be a positive number of seconds, got {seconds}");
    }
    let out = session_dir(args)?;
    let mut meta = SessionMeta {
        patient_pseudonym: args.pseudonym.clone(),
        task: args.task.clone(),
        notes: args.notes.clone(),
        ..SessionMeta::default()
    };
    let mut setup = DeviceSetup {
        configs,
        side,
        hand_length_m: hand.length_m,
        hand_breadth_m: hand.breadth_m,
        ..DeviceSetup::default()
    };
    let (source, sim_pacing) = source_of(args, sim, &mut setup, &mut meta)?;
    announce(args, seconds, &out)?;
    let outcome = record_headless(
        HeadlessRecording {
            source,
            setup,
            dir: out,
            meta,
            seconds,
            udp: args.stream.clone(),
            lsl: args.lsl.then_some(LslOptions {
                quaternions: args.lsl_quaternions,
            }),
            lsl_wait: std::time::Duration::from_secs_f64(args.lsl_wait),
            sim_pacing,
            calibration_store: calibration_store(args),
        },
        &mut progress_every_5_s(),
    )?;
    finish(&outcome)
}

/// The hand's size from `--hand-length-mm` and `--hand-breadth-mm`, m (`None`: the average hand).
#[derive(Clone, Copy, Debug)]
struct HandSize {
    length_m: Option<f64>,
    breadth_m: Option<f64>,
}

impl HandSize {
    fn of(args: &RecordArgs) -> anyhow::Result<HandSize> {
        let to_m = |mm: Option<f64>, what: &str, lo: f64, hi: f64| -> anyhow::Result<Option<f64>> {
            match mm {
                Some(v) if !(v.is_finite() && (lo..=hi).contains(&v)) => {
                    bail!("--hand-{what}-mm must be between {lo} and {hi} mm, got {v}")
                }
                v => Ok(v.map(|v| v / 1000.0)),
            }
        };
        Ok(HandSize {
            length_m: to_m(args.hand_length_mm, "length", 100.0, 300.0)?,
            breadth_m: to_m(args.hand_breadth_mm, "breadth", 40.0, 150.0)?,
        })
    }
}

/// `--out`, else a new session directory in the store.
fn session_dir(args: &RecordArgs) -> anyhow::Result<PathBuf> {
    if let Some(p) = &args.out {
        return Ok(p.clone());
    }
    let root = args.sessions.clone().unwrap_or_else(store::default_root);
    store::create_session_dir(
        &root,
        std::time::SystemTime::now(),
        args.pseudonym.as_deref(),
        args.task.as_deref(),
    )
    .with_context(|| format!("creating a session directory in {}", root.display()))
}

/// The USB base unit or the simulator, and how its time runs; the session says which it was (and
/// the simulator's strips and truth file).
fn source_of(
    args: &RecordArgs,
    sim: Option<SimConfig>,
    setup: &mut DeviceSetup,
    meta: &mut SessionMeta,
) -> anyhow::Result<(Source, Pacing)> {
    if let Some(serial) = &args.usb {
        meta.source = Some(SessionSource::Usb {
            serial: (!serial.is_empty()).then(|| serial.clone()),
        });
        let source = Source::Usb {
            serial: serial.clone(),
        };
        return Ok((source, Pacing::RealTime));
    }
    let Some(sim) = sim else {
        bail!("no simulator configuration");
    };
    setup.strip_fingers = sim.strip_fingers;
    meta.truth = Some(TRUTH_FILE.into());
    meta.source = Some(SessionSource::Sim {
        config: sim.clone(),
    });
    let pacing = if args.realtime || args.lsl {
        Pacing::RealTime
    } else {
        Pacing::AsFastAsPossible
    };
    Ok((Source::Sim(sim), pacing))
}

/// Says on stderr what is recorded where and what is streamed (checking `--lsl-wait` on the way).
fn announce(args: &RecordArgs, seconds: f64, out: &std::path::Path) -> anyhow::Result<()> {
    eprintln!("recording {seconds} s into {}", out.display());
    if let Some(target) = &args.stream {
        eprintln!("streaming joint angles at {LIVE_ANGLE_RATE_HZ} Hz to {target}");
    }
    if !(args.lsl_wait.is_finite() && (0.0..=3600.0).contains(&args.lsl_wait)) {
        bail!(
            "--lsl-wait must be between 0 and 3600 seconds, got {}",
            args.lsl_wait
        );
    }
    if args.lsl {
        eprintln!(
            "publishing on LSL: '{ANGLES_NAME}'{} and '{MARKERS_NAME}' (source id: the unit's serial)",
            if args.lsl_quaternions {
                format!(", '{QUATERNIONS_NAME}'")
            } else {
                String::new()
            }
        );
    }
    Ok(())
}

/// `--store`, else the default local calibration store; none with `--no-store`.
fn calibration_store(args: &RecordArgs) -> Option<CalibrationStore> {
    if args.no_store {
        return None;
    }
    args.store
        .clone()
        .or_else(CalibrationStore::default_dir)
        .map(CalibrationStore::new)
}

/// A line on stderr every 5 s of stream time: samples so far and lost.
fn progress_every_5_s() -> impl FnMut(&CaptureTally) -> bool {
    let mut next_report = 5.0;
    move |t| {
        if t.stream_time_s >= next_report {
            next_report += 5.0;
            let lost: u64 = t.gaps.iter().map(|g| u64::from(g.lost)).sum();
            eprintln!(
                "  {:6.1} s  {:>9} samples  {} lost",
                t.stream_time_s,
                t.acc_gyr.iter().sum::<u64>(),
                lost
            );
        }
        true
    }
}

/// The simulator the arguments describe.
fn sim_config(
    args: &RecordArgs,
    scenario: ScenarioKind,
    side: Side,
    hand: HandSize,
) -> anyhow::Result<SimConfig> {
    let mut fingers = Vec::new();
    for name in args.strips.iter().filter(|s| !s.is_empty()) {
        let f = Finger::from_name(name).with_context(|| {
            format!("--strips: '{name}' is not one of thumb, index, middle, ring, little")
        })?;
        fingers.push(f);
    }
    Ok(SimConfig {
        scenario,
        seed: args.seed,
        forearm: !args.no_forearm,
        realism_level: args.realism,
        realism: if args.ideal_sensors {
            SensorRealism::Ideal
        } else {
            SensorRealism::Realistic
        },
        magnetic_disturbance: args.disturbance || args.disturbance_cm.is_some(),
        disturbance_closest_m: args.disturbance_cm.map(|cm| f64::from(cm) / 100.0),
        faults: FaultPlan::parse(&args.faults)?,
        record_truth: true,
        side,
        hand_length_m: hand.length_m.unwrap_or(SimConfig::default().hand_length_m),
        hand_breadth_m: hand
            .breadth_m
            .unwrap_or(SimConfig::default().hand_breadth_m),
        patient: args.patient,
        tremor_hz: match args.tremor_hz {
            Some(f) if !(f.is_finite() && (1.0..=20.0).contains(&f)) => {
                bail!("--tremor-hz must be between 1 and 20 Hz, got {f}")
            }
            f => f,
        },
        ..SimConfig::default()
    }
    .with_strips(&fingers))
}

/// Writes the simulator's truth beside the session and says what was recorded.
fn finish(outcome: &HeadlessOutcome) -> anyhow::Result<()> {
    let dir = &outcome.dir;
    let unit = outcome.sim.as_ref().map(|s| s.unit());
    if let Some(truth) = unit.as_ref().and_then(|u| u.truth()) {
        let path = dir.join(TRUTH_FILE);
        let file =
            std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?;
        truth
            .write_csv(std::io::BufWriter::new(file))
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(u) = &outcome.udp {
        eprintln!("stream: {u}");
        let k = outcome.live_skips;
        if k.times > 0 {
            eprintln!(
                "stream: live processing fell behind and skipped {:.1} s of data ({} time(s)); \
                 the session has every sample",
                k.stream_s, k.times
            );
        }
    }
    if let Some(l) = &outcome.lsl {
        eprintln!("{l}");
    }
    for used in &outcome.stored_calibrations {
        eprintln!(
            "calibration of unit {:08X}: from the local store ({}, {}), not the unit's flash",
            used.unit_id, used.note, used.created_utc
        );
    }
    if let Some(e) = &outcome.calibration_store_error {
        eprintln!("warning: {e}");
    }
    let t = &outcome.tally;
    eprintln!(
        "done: {:.3} s, {} samples, {} gaps ({} samples lost) -> {}",
        t.stream_time_s,
        t.acc_gyr.iter().sum::<u64>() + t.mag.iter().sum::<u64>(),
        t.gaps.len(),
        t.gaps.iter().map(|g| u64::from(g.lost)).sum::<u64>(),
        dir.display()
    );
    match outcome.end {
        HeadlessEnd::Duration => Ok(()),
        HeadlessEnd::Cancelled => bail!(
            "recording cancelled; what was recorded is kept in {}",
            dir.display()
        ),
        HeadlessEnd::NoData => bail!(
            "no samples arrived for 30 s; stopped. What was recorded is kept in {}",
            dir.display()
        ),
    }
}
