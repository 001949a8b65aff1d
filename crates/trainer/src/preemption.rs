//! Preemption as clusters do it: SIGTERM (what SLURM sends at preemption, `scancel` and
//! `scontrol requeue`, and what `kill` sends) and SIGUSR1 (what `sbatch --signal=USR1@SECONDS`
//! sends ahead of the time limit) ask the process to stop. Once [`install`]ed, the signal only sets
//! a flag; training checks it between updates ([`requested`]), writes a checkpoint of the update it
//! has just finished, releases the run's lock and returns, and the binary exits with
//! [`EXIT_INTERRUPTED`]. Started again, the run resumes from that checkpoint with the results an
//! uninterrupted run has.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};

/// The exit code of a process stopped by [`SIGNALS`] after writing its checkpoint (documented in
/// docs/running.md, "Exit codes").
pub const EXIT_INTERRUPTED: u8 = 5;

/// The signals that ask a run to stop: SIGTERM and SIGUSR1.
pub const SIGNALS: [i32; 2] = [signal_hook::consts::SIGTERM, signal_hook::consts::SIGUSR1];

/// The last stopping signal received (0: none).
fn flag() -> &'static Arc<AtomicUsize> {
    static FLAG: OnceLock<Arc<AtomicUsize>> = OnceLock::new();
    FLAG.get_or_init(|| Arc::new(AtomicUsize::new(0)))
}

/// Makes [`SIGNALS`] set the stop flag instead of ending the process.
///
/// # Errors
/// The operating system's refusal to install a handler.
pub fn install() -> std::io::Result<()> {
    for signal in SIGNALS {
        signal_hook::flag::register_usize(signal, Arc::clone(flag()), signal as usize)?;
    }
    Ok(())
}

/// The stopping signal received, if any (its name, e.g. `SIGTERM`).
pub fn requested() -> Option<&'static str> {
    match flag().load(Ordering::Relaxed) {
        0 => None,
        s if s == signal_hook::consts::SIGTERM as usize => Some("SIGTERM"),
        s if s == signal_hook::consts::SIGUSR1 as usize => Some("SIGUSR1"),
        _ => Some("a stop signal"),
    }
}

/// Sets the stop flag as a signal would (tests, and a sweep parent stopping its own loop).
pub fn request(signal: i32) {
    flag().store(signal as usize, Ordering::Relaxed);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_signal_sets_the_flag_instead_of_ending_the_process() {
        install().unwrap();
        assert_eq!(requested(), None);
        signal_hook::low_level::raise(signal_hook::consts::SIGUSR1).unwrap();
        assert_eq!(requested(), Some("SIGUSR1"));
        flag().store(0, Ordering::Relaxed);
    }
}
