//! `handmocap check SESSION [--json]`: the attachment check run on a recorded session (e.g. one
//! recorded with `record --sim --scenario attachment-check`), the same steps and analysis as the app's
//! Attachment check screen; the verdict per sensor, the mounting correction a passed check calibrates,
//! and the result stored in `session.json` as a check run live stores it.

use std::path::PathBuf;

use handmocap_core::anatomy::Segment;
use handmocap_core::kinematics::attachment::segment_words;
use handmocap_session::derive::check::check_session;
use handmocap_session::recording::session::problems_text;

#[derive(Debug, clap::Args)]
pub struct CheckArgs {
    /// The session directory.
    pub session: PathBuf,
    /// Write the result as JSON on standard output: `passed`, `verdict`, the steps' times and per
    /// sensor `location`, `verdict` (`ok` or `fix`), `message` and `mounting_correction_deg`.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: &CheckArgs) -> anyhow::Result<()> {
    let c = check_session(&args.session)?;
    let correction = |s: Segment| c.mounting.as_ref().map(|m| m.correction_deg[s]);
    if args.json {
        let sensors: Vec<serde_json::Value> = c
            .checks
            .iter()
            .map(|k| {
                serde_json::json!({
                    "location": k.segment.name(),
                    "verdict": if k.ok() { "ok" } else { "fix" },
                    "message": if k.ok() { "sits as expected".to_owned() } else { problems_text(k) },
                    "mounting_correction_deg": correction(k.segment),
                })
            })
            .collect();
        let out = serde_json::json!({
            "passed": c.result.passed,
            "verdict": c.result.verdict,
            "flat_pose_s": c.result.flat_pose_s,
            "fist_pose_s": c.result.fist_pose_s,
            "sensors": sensors,
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!("{}", c.result.verdict);
        if let (Some(f), Some(g)) = (c.result.flat_pose_s, c.result.fist_pose_s) {
            println!(
                "flat hand {:.1}-{:.1} s, fist {:.1}-{:.1} s",
                f[0], f[1], g[0], g[1]
            );
        }
        println!("\nsensor                 verdict  mounting correction");
        for k in &c.checks {
            let corr = correction(k.segment).map_or("—".to_owned(), |d| format!("{d:.1}°"));
            println!(
                "{:<22} {:<8} {corr}",
                segment_words(k.segment),
                if k.ok() { "ok" } else { "FIX" }
            );
            if !k.ok() {
                println!("    {}", problems_text(k));
            }
        }
        if c.mounting.is_none() {
            println!(
                "\nThe check did not pass: the angles stay on the nominal strip layout until the \
                 sensors are fixed and checked again."
            );
        }
    }
    eprintln!("stored in {}", args.session.join("session.json").display());
    Ok(())
}
