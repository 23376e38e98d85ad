//! What the command line shows while a job runs: on a terminal, a bar over the
//! whole job (its fraction from the stages done, an ETA from their pace) naming
//! the stage at work, and a line per finished stage; elsewhere (a log, a pipe) one
//! line per finished stage; nothing with `--quiet`. All on stderr: stdout keeps
//! the summary.

use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use tomomesh::pipeline::{Progress, MESH_STAGES};

/// Steps of the bar: the job's fraction in thousandths.
const STEPS: u64 = 1000;

pub struct StageProgress {
    terminal: bool,
    /// The bar of the job at work (terminal only).
    bar: Mutex<Option<ProgressBar>>,
    /// When the stage at work began.
    since: Mutex<Instant>,
}

impl StageProgress {
    /// The progress for mesh jobs, the first one started; None with `quiet`.
    pub fn new(quiet: bool) -> Option<StageProgress> {
        if quiet {
            return None;
        }
        let progress = StageProgress {
            terminal: std::io::stderr().is_terminal(),
            bar: Mutex::new(None),
            since: Mutex::new(Instant::now()),
        };
        progress.start();
        Some(progress)
    }

    /// A job starts (the next scan of a batch): a new bar, the clock reset.
    pub fn start(&self) {
        *lock(&self.since) = Instant::now();
        if !self.terminal {
            return;
        }
        let bar = ProgressBar::new(STEPS);
        bar.set_style(
            ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {wide_bar} {percent:>3} % (ETA {eta}) {msg}",
            )
            .expect("a valid template"),
        );
        bar.set_message(MESH_STAGES[0]);
        bar.enable_steady_tick(std::time::Duration::from_millis(200));
        if let Some(old) = lock(&self.bar).replace(bar) {
            old.finish_and_clear();
        }
    }

    /// Clears the bar, before the summary is printed.
    pub fn finish(&self) {
        if let Some(bar) = lock(&self.bar).take() {
            bar.finish_and_clear();
        }
    }
}

/// The guarded value, even if a thread panicked holding it (a display only).
fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Progress for StageProgress {
    fn stage_done(&self, stage: &str, fraction: f64) -> bool {
        let mut since = lock(&self.since);
        let line = format!("{stage}: {:.1} s", since.elapsed().as_secs_f64());
        *since = Instant::now();
        match lock(&self.bar).as_ref() {
            Some(bar) => {
                bar.println(line);
                bar.set_position((fraction.clamp(0.0, 1.0) * STEPS as f64) as u64);
                let next = MESH_STAGES
                    .iter()
                    .skip_while(|&&s| s != stage)
                    .nth(1)
                    .copied()
                    .unwrap_or("writing the files");
                bar.set_message(next);
            }
            None => eprintln!("{line}"),
        }
        true
    }
}
