//! The seven screens side by side ([`Screens`]), each owning its state, and the one place that picks
//! the current screen's `ui`. It never commands the device (the screens' `Actions` do that).

use std::path::Path;

use super::Screen;
use super::actions::Actions;
use super::assessment::AssessmentScreen;
use super::check::CheckScreen;
use super::connect::ConnectScreen;
use super::context::ScreenContext;
use super::live::LiveScreen;
use super::patient::PatientScreen;
use super::review::ReviewScreen;
use super::setup::SetupScreen;

/// Every screen's state, kept while another screen is shown.
pub struct Screens {
    pub connect: ConnectScreen,
    pub setup: SetupScreen,
    pub live: LiveScreen,
    pub check: CheckScreen,
    pub assessment: AssessmentScreen,
    pub review: ReviewScreen,
    pub patient: PatientScreen,
}

impl Screens {
    /// The screens at start; Review lists the store at `sessions_root` at once.
    pub fn new(sessions_root: &Path) -> Screens {
        Screens {
            connect: ConnectScreen,
            setup: SetupScreen::default(),
            live: LiveScreen::default(),
            check: CheckScreen::default(),
            assessment: AssessmentScreen::default(),
            review: ReviewScreen::new(sessions_root),
            patient: PatientScreen::default(),
        }
    }

    /// The `screen`'s content for this frame.
    pub fn ui(
        &mut self,
        screen: Screen,
        ctx: &mut ScreenContext<'_>,
        ui: &mut egui::Ui,
    ) -> Actions {
        match screen {
            Screen::Connect => self.connect.ui(ctx, ui),
            Screen::Setup => self.setup.ui(ctx, ui),
            Screen::Live => self.live.ui(ctx, ui),
            Screen::Check => self.check.ui(ctx, ui),
            Screen::Assessment => self.assessment.ui(ctx, ui),
            Screen::Review => self.review.ui(ctx, ui),
            Screen::Patient => self.patient.ui(ctx, ui),
        }
    }

    /// Something moves without the device (a replay plays, a worker thread runs): keep repainting.
    pub fn is_moving(&self) -> bool {
        self.review.is_playing()
            || self.review.is_busy()
            || self.patient.is_busy()
            || self.assessment.is_busy()
    }
}
