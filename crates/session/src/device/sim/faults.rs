//! Fault plans for the simulator (`--faults`): strip unplug/replug, USB link drops, byte corruption and
//! host read stalls, parsed from `unplug:<finger>@<t0>-<t1>,usb-drop@<t0>-<t1>,corrupt:<p>,stall@<t0>-<t1>`.

use handmocap_core::anatomy::Finger;

/// A time window in stream seconds.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Window {
    pub start_s: f64,
    pub end_s: f64,
}

impl Window {
    pub fn contains(&self, t_s: f64) -> bool {
        t_s >= self.start_s && t_s < self.end_s
    }
}

/// Everything that should go wrong during a simulated recording.
#[derive(Clone, Debug, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct FaultPlan {
    /// A finger's strip is unplugged for the window, then plugged back in.
    pub unplug: Vec<(Finger, Window)>,
    /// The USB link is down for the window (the base unit keeps running).
    pub usb_drop: Vec<Window>,
    /// Probability that any byte on the way to the host is corrupted.
    pub corrupt_per_byte: Option<f64>,
    /// The host stops reading for the window, so the device's queues and FIFOs fill up.
    pub stall: Vec<Window>,
    /// The unit loses power (its USB cable pulled) at `start_s` of stream time for `end_s - start_s`
    /// seconds, then boots again: a new stream once the host restarts it.
    #[serde(default)]
    pub power_cut: Vec<Window>,
}

/// A fault specification that does not parse.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("--faults item {index} ('{item}'): {reason}")]
pub struct FaultSpecError {
    pub index: usize,
    pub item: String,
    pub reason: String,
}

fn parse_window(s: &str) -> Result<Window, String> {
    let (a, b) = s
        .split_once('-')
        .ok_or_else(|| format!("expected <t0>-<t1> in seconds, got '{s}'"))?;
    let start_s: f64 = a
        .trim()
        .parse()
        .map_err(|_| format!("'{a}' is not a time in seconds"))?;
    let end_s: f64 = b
        .trim()
        .parse()
        .map_err(|_| format!("'{b}' is not a time in seconds"))?;
    if !(start_s.is_finite() && end_s.is_finite() && start_s >= 0.0 && end_s > start_s) {
        return Err(format!(
            "window {start_s}-{end_s} must satisfy 0 <= t0 < t1"
        ));
    }
    Ok(Window { start_s, end_s })
}

impl FaultPlan {
    pub fn parse(spec: &str) -> Result<FaultPlan, FaultSpecError> {
        let mut plan = FaultPlan::default();
        for (index, item) in spec
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .enumerate()
        {
            let err = |reason: String| FaultSpecError {
                index: index + 1,
                item: item.to_owned(),
                reason,
            };
            if let Some(rest) = item.strip_prefix("unplug:") {
                let (finger, win) = rest
                    .split_once('@')
                    .ok_or_else(|| err("expected unplug:<finger>@<t0>-<t1>".into()))?;
                let finger = Finger::from_name(finger).ok_or_else(|| {
                    err(format!(
                        "'{finger}' is not one of thumb, index, middle, ring, little"
                    ))
                })?;
                plan.unplug.push((finger, parse_window(win).map_err(err)?));
            } else if let Some(win) = item.strip_prefix("usb-drop@") {
                plan.usb_drop.push(parse_window(win).map_err(err)?);
            } else if let Some(win) = item.strip_prefix("power-cut@") {
                plan.power_cut.push(parse_window(win).map_err(err)?);
            } else if let Some(win) = item.strip_prefix("stall@") {
                plan.stall.push(parse_window(win).map_err(err)?);
            } else if let Some(p) = item.strip_prefix("corrupt:") {
                let p: f64 = p
                    .parse()
                    .map_err(|_| err(format!("'{p}' is not a probability")))?;
                if !(0.0..=1.0).contains(&p) {
                    return Err(err(format!("probability {p} is outside 0..1")));
                }
                plan.corrupt_per_byte = Some(p);
            } else {
                return Err(err(
                    "unknown fault; use unplug:<finger>@<t0>-<t1>, usb-drop@<t0>-<t1>, power-cut@<t0>-<t1>, corrupt:<p>, stall@<t0>-<t1>"
                        .into(),
                ));
            }
        }
        Ok(plan)
    }

    pub fn link_down_at(&self, t_s: f64) -> bool {
        self.usb_drop.iter().any(|w| w.contains(t_s))
    }

    pub fn stalled_at(&self, t_s: f64) -> bool {
        self.stall.iter().any(|w| w.contains(t_s))
    }

    pub fn is_empty(&self) -> bool {
        *self == FaultPlan::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_fault_kind_parses_and_bad_items_say_which_and_why() {
        let p = FaultPlan::parse("unplug:index@5-8, usb-drop@10-11,corrupt:1e-4,stall@20-20.5")
            .unwrap();
        assert_eq!(
            p.unplug,
            vec![(
                Finger::Index,
                Window {
                    start_s: 5.0,
                    end_s: 8.0
                }
            )]
        );
        assert_eq!(p.usb_drop.len(), 1);
        assert_eq!(p.corrupt_per_byte, Some(1e-4));
        assert!(p.stalled_at(20.2) && !p.stalled_at(20.5));
        let e = FaultPlan::parse("stall@1-2,unplug:pinky@1-2").unwrap_err();
        assert_eq!(e.index, 2);
        assert!(e.to_string().contains("pinky"));
        assert!(FaultPlan::parse("stall@3-1").is_err());
        assert!(FaultPlan::parse("corrupt:2").is_err());
    }
}
