//! The participant's pages and the admin's in headless Chromium, as people
//! use them: the whole journey clicked and with the keyboard alone, the
//! animations (they play, start when seen, replay, keep both cars in view),
//! every page on every screen from 320 px (width, axe-core, touch targets),
//! and an experimenter's session on the dashboard.
//!
//! Needs Debian's `chromium` and `chromium-driver` (`.ci/run` installs
//! them). Where they are missing the tests are reported as ignored, with
//! the reason printed first; under CI=true they run and fail without the
//! tools. EXEMPLAR_SKIP_BROWSER=1 skips them on purpose. (A test binary of
//! its own with libtest-mimic's harness: whether to skip is decided when
//! the tests run, not when they are compiled.)

#[path = "../it/server/helpers.rs"]
#[allow(dead_code)]
mod helpers;

mod admin;
mod journey;
mod keyboard;
mod layout;
mod support;
mod viewing;

use libtest_mimic::{Arguments, Trial};

/// Why the browser tests cannot run here, if they cannot (never under
/// CI=true: there a missing tool is a failure).
fn skip_reason() -> Option<String> {
    if std::env::var("EXEMPLAR_SKIP_BROWSER").is_ok_and(|v| v == "1") {
        return Some("EXEMPLAR_SKIP_BROWSER=1".into());
    }
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        return None;
    }
    let missing: Vec<&str> = [
        ("chromium", "/usr/bin/chromium"),
        ("chromedriver", "chromedriver"),
    ]
    .into_iter()
    .filter(|(_, program)| !on_path(program))
    .map(|(name, _)| name)
    .collect();
    (!missing.is_empty()).then(|| {
        format!(
            "{} not installed (Debian's chromium and chromium-driver; .ci/run installs them)",
            missing.join(" and ")
        )
    })
}

fn on_path(program: &str) -> bool {
    let path = std::path::Path::new(program);
    if path.is_absolute() {
        return path.is_file();
    }
    std::env::var_os("PATH")
        .map(|paths| std::env::split_paths(&paths).any(|dir| dir.join(program).is_file()))
        .unwrap_or(false)
}

/// A test as a libtest-mimic trial: its own runtime, a panic is a failure.
fn trial<F>(name: &str, test: fn() -> F) -> Trial
where
    F: std::future::Future<Output = ()> + 'static,
{
    Trial::test(name, move || {
        tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .expect("a tokio runtime")
            .block_on(test());
        Ok(())
    })
}

/// A test of the slow tier: ignored unless asked for (`--ignored`).
fn slow(t: Trial) -> Trial {
    t.with_kind("slow")
}

fn main() {
    let args = Arguments::from_args();
    let skip = skip_reason();
    if let Some(reason) = &skip {
        eprintln!("browser tests skipped: {reason}");
    }
    let trials = vec![
        trial(
            "journey::a_person_takes_the_whole_journey_in_chromium_and_the_animation_plays_and_replays",
            journey::a_person_takes_the_whole_journey_in_chromium_and_the_animation_plays_and_replays,
        ),
        trial(
            "layout::every_kind_of_page_fits_every_screen_passes_axe_has_large_targets_and_keeps_both_cars_in_view",
            layout::every_kind_of_page_fits_every_screen_passes_axe_has_large_targets_and_keeps_both_cars_in_view,
        ),
        slow(trial(
            "layout::every_page_of_a_journey_fits_every_screen_passes_axe_has_large_targets_and_keeps_both_cars_in_view",
            layout::every_page_of_a_journey_fits_every_screen_passes_axe_has_large_targets_and_keeps_both_cars_in_view,
        )),
        trial(
            "viewing::scenes_start_when_seen_and_the_page_says_which_options_were_not_played",
            viewing::scenes_start_when_seen_and_the_page_says_which_options_were_not_played,
        ),
        trial(
            "keyboard::the_whole_journey_can_be_taken_with_the_keyboard_alone",
            keyboard::the_whole_journey_can_be_taken_with_the_keyboard_alone,
        ),
        trial(
            "admin::an_experimenter_logs_in_reads_the_dashboard_opens_a_participant_and_pauses_the_study",
            admin::an_experimenter_logs_in_reads_the_dashboard_opens_a_participant_and_pauses_the_study,
        ),
    ];
    // Skipped, they are reported as ignored; and asked for the ignored
    // ones (the slow tier: `-- --ignored`), a machine without the tools
    // runs none of them rather than failing them.
    let trials = if skip.is_some() && (args.ignored || args.include_ignored) {
        Vec::new()
    } else {
        trials
            .into_iter()
            .map(|t| {
                let slow = t.kind() == "slow";
                t.with_ignored_flag(slow || skip.is_some())
            })
            .collect()
    };
    libtest_mimic::run(&args, trials).exit();
}
