//! The kill matrix (issue 8), for the roles not covered elsewhere (controller: swap.rs,
//! logger: logger.rs): killing sensor-noise starves the controllers; the plant keeps
//! ticking, counts the misses, the launcher restarts the sensor and the loop resumes.

use std::time::{Duration, Instant};

use serde_json::Value;

use crate::common::*;

const LIMIT: Duration = Duration::from_secs(90);

#[test]
fn killed_sensor_noise_is_restarted_and_the_loop_resumes() {
    let d = domain("kill-sensor");
    let child = balance(&[
        "launch",
        "--mode",
        "realtime",
        "--duration",
        "5",
        "--domain",
        &d,
        "--quiet",
        "--viewer",
        "none",
    ])
    .spawn()
    .unwrap();
    let start = Instant::now();
    let sensor_pid = loop {
        assert!(start.elapsed() < LIMIT, "the graph did not start");
        std::thread::sleep(Duration::from_millis(50));
        let Some(s) = status(&d) else { continue };
        if s["ticks"].as_u64().unwrap_or(0) < 1000 {
            continue;
        }
        let node = run(&["doctor", "--domain", &d], LIMIT);
        let text = String::from_utf8_lossy(&node.stdout).to_string();
        let line = text
            .lines()
            .find(|l| l.trim_start().starts_with("sensor-noise"))
            .expect("sensor-noise in doctor");
        let pid: i32 = line.split_whitespace().nth(2).unwrap().parse().unwrap();
        break pid;
    };
    // SAFETY: a process of our own test's graph.
    unsafe { libc::kill(sensor_pid, libc::SIGKILL) };
    // The loop resumes: the active controller answers current ticks again.
    let resumed = Instant::now();
    loop {
        assert!(
            resumed.elapsed() < Duration::from_secs(10),
            "the loop did not resume after the sensor was restarted"
        );
        std::thread::sleep(Duration::from_millis(50));
        let Some(s) = status(&d) else { continue };
        let ticks = s["ticks"].as_u64().unwrap_or(0);
        let active = s["active_controller"].as_str().unwrap_or("").to_string();
        let answered = s["controllers"]
            .as_array()
            .and_then(|cs| cs.iter().find(|c| c["name"] == active.as_str()))
            .and_then(|c| c["last_tick"].as_u64());
        if s["deadline_misses"].as_u64().unwrap_or(0) > 0
            && answered.is_some_and(|t| t + 5 >= ticks)
        {
            break;
        }
    }
    let out = wait_with_watchdog(child, LIMIT);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = summary(&out);
    assert_eq!(s["ticks"], 5000, "the plant stopped ticking");
    let sensors: Vec<&Value> = s["processes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| p["role"] == "sensor-noise")
        .collect();
    assert_eq!(sensors.len(), 2, "killed and restarted: {sensors:?}");
    assert_eq!(sensors[0]["exit"]["signal"], 9);
    assert!(
        s["deadline_misses"].as_u64().unwrap() > 0,
        "starvation is counted"
    );
    assert!(leftovers(&d).is_empty(), "{:?}", leftovers(&d));
}
