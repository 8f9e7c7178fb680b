//! Progress on long work (episodes, training, Δ-Net scoring): a bar on
//! stderr, hidden when stderr is not a terminal. A leaf: every module may use it.

/// A progress bar of `len` steps labelled `what`.
pub fn progress(len: u64, what: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(len);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{msg:>14} [{bar:30}] {pos}/{len} {elapsed_precise} eta {eta}",
        )
        .expect("static template")
        .progress_chars("=> "),
    );
    bar.set_message(what.to_string());
    bar
}

/// Writes `line()` to stderr as one `scage:` line when `bar` is hidden
/// (stderr is not a terminal: a background run with its log on disk), so
/// long stages still say how far they are.
pub fn log_if_hidden(bar: &indicatif::ProgressBar, line: impl FnOnce() -> String) {
    if bar.is_hidden() {
        eprintln!("scage: {}", line());
    }
}
