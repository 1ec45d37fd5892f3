//! The embedded web viewer in a real browser (issue 5): a running graph's viewer URL (printed
//! by the launcher) opens in headless Chromium, the viewer follows our recording on the
//! dashboard's `sim_time` timeline with data arriving, and the dashboard's views are drawn
//! (each controller's colour is on screen, and so is the 3D view's robot, found by the colour
//! of its track). Driven by tests/browser/viewer.mjs (playwright-core); the screenshot is
//! kept at `target/tmp/browser/viewer.png`.
//!
//! Chromium (Debian's `chromium`), Node.js and `npm ci` in tests/browser are prerequisites
//! that `.ci/run` installs. Under CI (`CI` set, as `.ci/run` runs) a missing prerequisite
//! fails the test. Elsewhere — the README's promise is that `cargo test` works with only the
//! Rust toolchain — it prints what is missing and how to install it, and checks nothing.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use crate::common::*;
use crate::logger::{stderr_lines, wait_for_line};

const LIMIT: Duration = Duration::from_secs(300);

fn browser_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/browser")
}

fn prerequisites() -> Option<(PathBuf, PathBuf)> {
    let chromium = PathBuf::from(
        std::env::var("BALANCE_CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into()),
    );
    let dir = browser_dir();
    let node = Command::new("node").arg("--version").output();
    let missing = if !chromium.exists() {
        Some(format!(
            "{} is missing: install Chromium (`apt-get install chromium`, as .ci/run does) or set BALANCE_CHROMIUM",
            chromium.display()
        ))
    } else if !node.map(|o| o.status.success()).unwrap_or(false) {
        Some(
            "node is missing: install Node.js (`apt-get install nodejs npm`, as .ci/run does)"
                .into(),
        )
    } else if !dir.join("node_modules/playwright-core").exists() {
        Some(format!(
            "playwright-core is missing: run `npm ci` in {} (.ci/run does)",
            dir.display()
        ))
    } else {
        None
    };
    match missing {
        None => Some((chromium, dir.join("viewer.mjs"))),
        Some(why) if std::env::var_os("CI").is_some() => panic!("{why}"),
        Some(why) => {
            eprintln!("NOT CHECKED: the real-browser test of the web viewer needs a browser: {why}; `bash .ci/run` installs everything and runs the tests");
            None
        }
    }
}

#[test]
fn embedded_web_viewer_shows_the_dashboard() {
    let Some((chromium, script)) = prerequisites() else {
        return;
    };
    let artifacts = Path::new(env!("CARGO_TARGET_TMPDIR")).join("browser");
    std::fs::create_dir_all(&artifacts).unwrap();
    let screenshot = artifacts.join("viewer.png");
    let _ = std::fs::remove_file(&screenshot);

    let d = domain("browser");
    let mut launcher = balance(&[
        "launch",
        "--mode",
        "realtime",
        "--duration",
        "0",
        "--domain",
        &d,
        "--quiet",
        // A slow loop with blocking waits leaves the CPU to the browser's software rasterizer.
        "--wait",
        "event",
        "--rate-hz",
        "250",
    ])
    .spawn()
    .unwrap();
    let lines = stderr_lines(&mut launcher);
    let (line, _) = wait_for_line(&lines, Duration::from_secs(60), |l| {
        l.contains("logger: web viewer at ")
    });
    let url = line
        .split("web viewer at ")
        .nth(1)
        .unwrap()
        .trim()
        .to_owned();
    assert!(url.starts_with("http://127.0.0.1:"), "{url}");

    let colours: Vec<String> = (0..3)
        .map(|i| {
            let [r, g, b] = balance_dashboards::controller_color(i);
            format!("{r},{g},{b}")
        })
        .collect();
    let [r, g, b] = balance_logger::robot::TRACK_COLOR;
    let robot = format!("{r},{g},{b}");
    let node = Command::new("node")
        .arg(&script)
        .args([
            url.as_str(),
            screenshot.to_str().unwrap(),
            d.as_str(),
            &colours.join(";"),
            &robot,
            "180",
        ])
        .env("BALANCE_CHROMIUM", &chromium)
        .current_dir(browser_dir())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("cannot start node");
    let browser = wait_with_watchdog(node, LIMIT);

    // SAFETY: signalling our own child.
    unsafe { libc::kill(launcher.id() as i32, libc::SIGINT) };
    let out = wait_with_watchdog(launcher, LIMIT);
    let stdout = String::from_utf8_lossy(&browser.stdout);
    let stderr = String::from_utf8_lossy(&browser.stderr);
    assert!(
        browser.status.success(),
        "the viewer check failed (screenshot: {}):\n{stdout}\n{stderr}",
        screenshot.display()
    );
    let result: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(result["rid"], d.as_str(), "{result}");
    assert_eq!(result["timeline"], "sim_time", "{result}");
    assert!(
        result["robot_pixels"].as_u64().unwrap_or(0) >= 100,
        "the 3D view's robot is not on screen: {result}"
    );
    assert!(
        screenshot.exists(),
        "no screenshot at {}",
        screenshot.display()
    );
    assert!(out.status.success(), "the graph did not stop cleanly");
    assert!(leftovers(&d).is_empty(), "left behind: {:?}", leftovers(&d));
}
