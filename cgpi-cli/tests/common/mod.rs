//! Support shared by cgpi-cli's test files.

use std::path::Path;
use std::process::Command;

/// Runs headless Chromium with `args` after the flags `.ci/setup.sh`'s
/// Chromium needs on this closed network (a fresh profile under `base`),
/// and returns its stdout; fails the test when Chromium does.
pub fn chromium(base: &Path, args: &[&str]) -> Vec<u8> {
    let out = Command::new("chromium")
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            &format!("--user-data-dir={}", base.join("profile").display()),
        ])
        .args(args)
        .output()
        .expect("chromium is installed by .ci/setup.sh");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

/// The DOM of `page` as headless Chromium parsed and rendered it.
pub fn chromium_dom(base: &Path, page: &Path) -> String {
    let url = format!("file://{}", page.display());
    String::from_utf8(chromium(base, &["--dump-dom", &url])).unwrap()
}
