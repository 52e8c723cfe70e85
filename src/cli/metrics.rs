//! `handmocap metrics SESSION [--json]`: the session's clinical scores (`assessment`,
//! docs/ASSESSMENT.md): range of motion per joint in words, TAM or TPM per finger with its grade,
//! individuation, thumb opposition, and per task smoothness and speed.

use std::path::PathBuf;

use handmocap_session::assessment::{compare_with_other_hand, score_session};

#[derive(Debug, clap::Args)]
pub struct MetricsArgs {
    /// The session directory.
    pub session: PathBuf,
    /// Write the scores as JSON on standard output (the schema is in docs/ASSESSMENT.md).
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: &MetricsArgs) -> anyhow::Result<()> {
    let (derived, mut m) = score_session(&args.session)?;
    compare_with_other_hand(&args.session, &derived.meta, &mut m);
    if let Some(damage) = &derived.series.damage {
        eprintln!("warning: {damage}; scoring the data before it");
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&m)?);
        return Ok(());
    }
    let opt = |v: Option<f64>, unit: &str| v.map_or("—".to_owned(), |v| format!("{v:.0}{unit}"));
    println!(
        "protocol: {}",
        m.protocol
            .as_deref()
            .unwrap_or("none (the whole session is scored)")
    );
    if let Some(c) = &m.completion {
        println!("run: {}", c.words());
        if !c.complete {
            println!(
                "  the scores below are of the tasks that ran, and are not graded: repeat the \
                 assessment to grade them"
            );
        }
    }
    println!("normal values: {}", m.normal_source);
    if let Some((date, side)) = &m.other_hand {
        println!("other hand: the {side} hand's session of {date}");
    }
    println!(
        "\nfinger    TAM    % normal  grade      TPM   individuation  opposition  % other hand"
    );
    let fingers = handmocap_core::anatomy::Finger::ALL
        .into_iter()
        .filter_map(|f| m.fingers.get(f.name()).map(|s| (f.name(), s)));
    for (name, f) in fingers {
        println!(
            "{name:<8} {:>5} {:>9}  {:<9} {:>5}   {:>13}  {:>10}  {:>12}",
            opt(f.tam_deg, "°"),
            opt(f.tam_percent.or(f.tpm_percent), " %"),
            f.grade.as_deref().unwrap_or("—"),
            opt(f.tpm_deg, "°"),
            f.individuation
                .map_or("—".to_owned(), |v| format!("{v:.2}")),
            opt(f.opposition_mm, " mm"),
            opt(f.percent_of_other_hand, " %"),
        );
    }
    println!("\njoint          flexion range     extension");
    let joints = handmocap_core::anatomy::Joint::all()
        .filter_map(|j| m.joints.get(&j.name()).map(|s| (j.name(), s)));
    for (name, j) in joints {
        println!(
            "{name:<14} {:>5.0}° to {:>4.0}°   {}",
            j.flexion_min_deg, j.flexion_max_deg, j.extension
        );
    }
    if !m.tasks.is_empty() {
        println!(
            "\ntask                              movements  SPARC   peak speed  movement time"
        );
        for t in &m.tasks {
            println!(
                "{:<33} {:>9}  {:>5}  {:>10}  {:>13}",
                t.name,
                t.movements,
                t.sparc.map_or("—".to_owned(), |v| format!("{v:.2}")),
                opt(t.peak_speed_deg_s, " °/s"),
                t.movement_time_s
                    .map_or("—".to_owned(), |v| format!("{v:.2} s")),
            );
        }
    }
    Ok(())
}
