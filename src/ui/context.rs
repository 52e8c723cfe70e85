//! What the screens share in one frame ([`ScreenContext`]) and the hand model several of them pose
//! ([`HandModels`]). It never holds the acquisition service itself: screens ask it for things
//! through the [`Actions`](super::Actions) they return.

use std::path::Path;

use handmocap_core::anatomy::{HandModel, Side};
use handmocap_session::acquisition::{DeviceSetup, LiveFrame, Status};

use super::Settings;
use super::history::History;

/// Where remote control listens and how many commands it answered, or why it cannot listen.
pub type RemoteState = Result<Option<(std::net::SocketAddr, u64)>, String>;

/// What every screen may read (and the little it may change) in one frame. Everything else a screen
/// needs is its own state.
#[derive(Debug)]
pub struct ScreenContext<'a> {
    /// The acquisition service's last status: every screen shows the device, the connection or the
    /// recording from it, and none may change it (they send commands instead).
    pub status: &'a Status,
    /// The persisted settings: several screens edit their part (the simulator on Connect and Check,
    /// the plotted joints on Live and Review, the 3D view's preset on every 3D view), and the app
    /// saves them as one.
    pub settings: &'a mut Settings,
    /// The session store: Live and Assessment record into it, Patient scores the sessions in it.
    pub sessions_root: &'a Path,
    /// The patient's pseudonym, typed on Setup and written into the sessions Live and Assessment
    /// record.
    pub pseudonym: &'a mut String,
    /// The live plot history, filled by the app from every live frame: Live plots it, Assessment
    /// plots it and counts the repetitions in it.
    pub history: &'a History,
    /// The newest live frame: Live and Check pose the 3D hand from it.
    pub latest: Option<&'a LiveFrame>,
    /// The hand model of the current setup, built once per hand size for Live, Check and
    /// Assessment.
    pub hand: &'a mut HandModels,
    /// A wgpu render state is there, so the 3D views (Live, Check, Assessment, Review) can draw.
    pub has_3d: bool,
    /// Remote control's state: the app owns the listener (it lives across screens), Live shows it.
    pub remote: RemoteState,
}

/// The hand model of the current setup and the (length, breadth, side) it was built for, so it is
/// built once per hand size and side, not every frame.
#[derive(Debug, Default)]
pub struct HandModels {
    built: Option<(HandSizeKey, HandModel)>,
}

/// What a hand model is built from: hand length and breadth (m; `None`: the average hand) and side.
type HandSizeKey = (Option<f64>, Option<f64>, Side);

impl HandModels {
    /// The hand model of `setup` (size and side), built when they changed.
    pub fn for_setup(&mut self, setup: &DeviceSetup) -> Option<&HandModel> {
        let key = (setup.hand_length_m, setup.hand_breadth_m, setup.side);
        match &self.built {
            Some((k, _)) if *k == key => {}
            _ => {
                let m = handmocap_session::derive::angles::session_model(&setup.meta()).ok()?;
                self.built = Some((key, m));
            }
        }
        self.built.as_ref().map(|(_, m)| m)
    }
}
