//! What the command line shows: standard output that ends quietly on a closed pipe,
//! progress bars, and the harness's log.

use anyhow::Result;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// Writes `text` to standard output. A closed pipe (`piaf inspect … | head`) ends the
/// output quietly instead of panicking, as a Unix tool does.
pub fn print_stdout(text: &str) -> Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
}

/// The progress bar of a render of `samples` samples (spp × pixels).
pub fn tracing_bar(samples: u64) -> ProgressBar {
    let bar = ProgressBar::new(samples);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} tracing [{bar:30}] {msg} {rate} samples/s, ETA {eta}",
        )
        .expect("a valid progress template")
        .with_key(
            "rate",
            |state: &indicatif::ProgressState, w: &mut dyn std::fmt::Write| {
                let _ = w.write_str(&human_rate(state.per_sec()));
            },
        )
        .progress_chars("=> "),
    );
    bar
}

/// The progress bar of the Poisson filter over the pieces of the image (16 rows by half
/// its width each). Hidden until [`show_filtering`] gives it their number (the other
/// methods never do), and where standard error is not a terminal, as the render's is.
pub fn filtering_bar() -> ProgressBar {
    let bar = ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::hidden());
    bar.set_style(
        ProgressStyle::with_template("{spinner} filtering [{bar:30}] {percent} %, ETA {eta}")
            .expect("a valid progress template")
            .progress_chars("=> "),
    );
    bar
}

/// Shows `bar` ([`filtering_bar`]) over `pieces` pieces, its estimate of the time left
/// starting now (not with noise removal, which came before), unless it already is.
pub fn show_filtering(bar: &ProgressBar, pieces: u64) {
    if bar.length() != Some(pieces) {
        bar.set_length(pieces);
        bar.set_draw_target(ProgressDrawTarget::stderr());
        bar.reset_eta();
    }
}

/// A rate as people read it: 950, 256 k, 2.5 M.
fn human_rate(per_second: f64) -> String {
    match per_second {
        r if r >= 1e6 => format!("{:.1} M", r / 1e6),
        r if r >= 1e3 => format!("{:.0} k", r / 1e3),
        r => format!("{r:.0}"),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn rates_read_as_people_say_them() {
        assert_eq!(super::human_rate(256_400.0), "256 k");
        assert_eq!(super::human_rate(2_540_000.0), "2.5 M");
        assert_eq!(super::human_rate(950.0), "950");
    }
}

/// The harness's log on standard error, with a bar for long renders.
#[derive(Default)]
pub struct ErrLog {
    bar: std::sync::Mutex<Option<(ProgressBar, u64)>>,
}

impl piaf::Log for ErrLog {
    fn note(&self, text: &str) {
        match &*self.bar.lock().expect("the bar's lock") {
            Some((bar, _)) => bar.println(format!("piaf: {text}")),
            None => eprintln!("piaf: {text}"),
        }
    }
    fn tracing_started(&self, samples: u64) {
        *self.bar.lock().expect("the bar's lock") = Some((tracing_bar(samples), samples));
    }
    fn tracing_progress(&self, done: u32, total: u32) {
        if let Some((bar, samples)) = &*self.bar.lock().expect("the bar's lock") {
            bar.set_position(samples / total.max(1) as u64 * done as u64);
            bar.set_message(format!("{done}/{total} spp"));
        }
    }
    fn tracing_finished(&self) {
        if let Some((bar, _)) = self.bar.lock().expect("the bar's lock").take() {
            bar.finish_and_clear();
        }
    }
}
