//! SIGINT/SIGTERM: the first asks the running case to checkpoint at the next
//! step boundary and stop ([`EXIT_INTERRUPTED`]); a second one exits at once
//! with [`EXIT_NOW`] (the last checkpoint written stays valid: checkpoints
//! are renamed into place only when complete).

use signal_hook::consts::{SIGINT, SIGTERM};

use crate::engine::Control;

/// Exit code after a graceful stop on a signal: checkpoint written, case requeued.
pub const EXIT_INTERRUPTED: u8 = 3;
/// Exit code of a second signal: immediate exit.
pub const EXIT_NOW: i32 = 130;

/// Routes SIGINT and SIGTERM to `control`'s interrupt flag.
pub fn install(control: &Control) -> anyhow::Result<()> {
    for sig in [SIGINT, SIGTERM] {
        // Registered first, so it sees the flag as the previous signal left it.
        signal_hook::flag::register_conditional_shutdown(sig, EXIT_NOW, control.interrupt.clone())?;
        signal_hook::flag::register(sig, control.interrupt.clone())?;
    }
    Ok(())
}
