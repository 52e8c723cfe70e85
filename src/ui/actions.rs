//! What a screen asks for in one frame ([`Actions`]): commands for the acquisition service and the
//! moves between screens. Screens only collect them; the app carries them out.

use std::path::PathBuf;

use handmocap_session::acquisition::Command;

use super::Screen;

/// What a screen asks for in one frame. Screens return it instead of acting, so every command to the
/// acquisition service goes through the app's `apply`.
#[must_use = "a screen's actions do nothing until the app applies them"]
#[derive(Debug, Default)]
pub struct Actions(pub(super) Vec<Action>);

/// One thing a screen asks for.
#[derive(Debug)]
pub(super) enum Action {
    /// A command for the acquisition service.
    Device(Box<Command>),
    /// Forget the live plot history (a new source, setup or recording restarts stream time).
    ClearHistory,
    /// Show another screen.
    Show(Screen),
    /// Open a session on the Review screen and show it.
    Review(PathBuf),
    /// Show a patient's sessions on the Patient screen.
    Patient(String),
    /// Start or stop remote control as the settings now say.
    SetRemote,
}

impl Actions {
    pub(super) fn device(&mut self, command: Command) {
        self.0.push(Action::Device(Box::new(command)));
    }

    pub(super) fn clear_history(&mut self) {
        self.0.push(Action::ClearHistory);
    }

    pub(super) fn show(&mut self, screen: Screen) {
        self.0.push(Action::Show(screen));
    }

    pub(super) fn review(&mut self, dir: PathBuf) {
        self.0.push(Action::Review(dir));
    }

    pub(super) fn patient(&mut self, pseudonym: String) {
        self.0.push(Action::Patient(pseudonym));
    }

    pub(super) fn set_remote(&mut self) {
        self.0.push(Action::SetRemote);
    }
}
