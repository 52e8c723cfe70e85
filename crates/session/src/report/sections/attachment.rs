//! The Attachment check section: the stored check's result, verdict and findings. It never runs a
//! check.

use super::capitalised;
use crate::recording::SessionMeta;
use crate::report::flow::Flow;
use crate::report::pdf::Rgb;

pub(super) fn attachment_section(flow: &mut Flow, meta: &SessionMeta) {
    flow.heading("Attachment check", 30.0);
    match &meta.attachment_check {
        None => flow.key_value("Result", "not performed", Rgb::MUTED),
        Some(check) => {
            let (text, colour) = if check.passed {
                ("passed", Rgb::OK)
            } else {
                ("NOT passed", Rgb::WARN)
            };
            flow.key_value("Result", text, colour);
            let when = match (&check.checked_utc, check.flat_pose_s) {
                (Some(utc), None) => format!(
                    "{} UTC, before this recording on the same connection",
                    utc.replace('T', " ").trim_end_matches('Z')
                ),
                (Some(utc), Some(_)) => format!(
                    "{} UTC, during this recording",
                    utc.replace('T', " ").trim_end_matches('Z')
                ),
                (None, Some(_)) => "during this recording".to_owned(),
                (None, None) => "before this recording".to_owned(),
            };
            flow.key_value("Done", &when, Rgb::TEXT);
            if !check.verdict.trim().is_empty() {
                flow.key_value("Verdict", &check.verdict, Rgb::TEXT);
            }
            if let Some([a, b]) = check.flat_pose_s {
                flow.key_value("Flat-hand step", &format!("{a:.1}-{b:.1} s"), Rgb::TEXT);
            }
            for f in &check.findings {
                let colour = if f.ok { Rgb::TEXT } else { Rgb::WARN };
                let mark = if f.ok { "ok" } else { "check" };
                flow.key_value(
                    &capitalised(&f.segment.replace('_', " ")),
                    &format!("{mark}: {}", f.message),
                    colour,
                );
            }
        }
    }
}
