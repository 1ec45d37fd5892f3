//! Graphs of one user are not readable or writable by another: every shared-memory segment,
//! socket and record iceoryx2 creates for a domain has no group or other permission bits
//! (see SECURITY.md for the threat model).

use std::os::unix::fs::PermissionsExt;
use std::time::{Duration, Instant};

use crate::common::*;

#[test]
fn domain_files_are_private_to_their_user() {
    let d = domain("perm");
    let child = balance(&[
        "launch",
        "--mode",
        "realtime",
        "--duration",
        "3",
        "--domain",
        &d,
        "--quiet",
        "--viewer",
        "none",
    ])
    .spawn()
    .unwrap();
    let start = Instant::now();
    let mut files = Vec::new();
    while files.len() < 10 {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the graph did not start"
        );
        std::thread::sleep(Duration::from_millis(50));
        files = leftovers(&d);
    }
    for f in &files {
        let Ok(meta) = std::fs::metadata(f) else {
            continue;
        };
        let mode = meta.permissions().mode() & 0o777;
        assert_eq!(
            mode & 0o077,
            0,
            "{f} has mode {mode:o}: group or others may access it"
        );
    }
    let out = wait_with_watchdog(child, Duration::from_secs(60));
    assert!(out.status.success());
}
