use std::path::Path;

fn main() {
    // Re-embed the migrations when they change (sqlx::migrate!).
    println!("cargo:rerun-if-changed=migrations");

    // The headless-browser tests need Debian's chromium and chromium-driver.
    // Where they are missing, the tests are compiled as ignored, so that
    // `cargo test` says plainly that they were skipped (and why) instead of
    // failing or passing silently; under CI=true they always run (and fail
    // without the tools). EXEMPLAR_SKIP_BROWSER=1 skips them on purpose.
    println!("cargo:rustc-check-cfg=cfg(no_browser)");
    println!("cargo:rerun-if-env-changed=CI");
    println!("cargo:rerun-if-env-changed=EXEMPLAR_SKIP_BROWSER");
    println!("cargo:rerun-if-changed=/usr/bin");
    let ci = std::env::var("CI").is_ok_and(|v| v == "true");
    let skip = std::env::var("EXEMPLAR_SKIP_BROWSER").is_ok_and(|v| v == "1");
    let installed = Path::new("/usr/bin/chromium").exists() && on_path("chromedriver");
    if skip || (!installed && !ci) {
        println!("cargo:rustc-cfg=no_browser");
    }
}

fn on_path(program: &str) -> bool {
    std::env::var_os("PATH")
        .map(|paths| std::env::split_paths(&paths).any(|dir| dir.join(program).is_file()))
        .unwrap_or(false)
}
