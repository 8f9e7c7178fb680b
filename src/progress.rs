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
