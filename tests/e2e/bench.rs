//! `balance bench` itself works: a quick run reports every figure it promises, with values a
//! real measurement gives (positive rates, latencies, ordered percentiles). Speed targets are
//! not asserted here; they belong to the benchmark's own output (docs/PERFORMANCE.md).

use std::time::Duration;

use crate::common::*;

#[test]
fn quick_bench_reports_every_figure() {
    let out = run(
        &["bench", "--quick", "--json", "--rates", "1000,10000"],
        // A hang guard: the quick bench takes about 40 s here, several times that when loaded.
        Duration::from_secs(300),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    let l = &r["lockstep"];
    for key in [
        "steps_per_s",
        "ratio_to_ring",
        "with_4_shadows_steps_per_s",
        "in_process_steps_per_s",
    ] {
        assert!(l[key].as_f64().unwrap() > 0.0, "lockstep.{key}: {l}");
    }
    for wait in ["event", "hybrid", "spin"] {
        assert!(
            r["ring_unpaced"][wait]["round_trips_per_s"]
                .as_f64()
                .unwrap()
                > 0.0
        );
        assert_eq!(
            l["by_wait"][wait]["fell"], false,
            "lockstep {wait}: {}",
            l["by_wait"][wait]
        );
    }
    let rt = r["realtime"].as_array().unwrap();
    assert_eq!(rt.len(), 3, "two hybrid rates and 1 kHz event");
    for run in rt {
        for side in ["graph", "ring"] {
            let lat = &run[side]["latency"];
            let (p50, p99, max) = (
                lat["p50_us"].as_f64().unwrap(),
                lat["p99_us"].as_f64().unwrap(),
                lat["max_us"].as_f64().unwrap(),
            );
            assert!(0.0 < p50 && p50 <= p99 && p99 <= max.ceil(), "{side} {run}");
            assert!(run[side]["cpu_share_total"].as_f64().unwrap() > 0.0);
        }
    }
    let logger = r["logger"].as_array().unwrap();
    assert_eq!(logger.len(), 3, "1 kHz, 10 kHz and lockstep: {logger:?}");
    for run in logger {
        for key in ["samples_per_s", "rows_per_s", "cpu_share", "rrd_bytes"] {
            assert!(run[key].as_f64().unwrap() > 0.0, "logger {key}: {run}");
        }
        assert!(
            run["lost_samples"].is_u64() && run["dropped_rows"].is_u64(),
            "{run}"
        );
    }
    let compare = r["compare"].as_array().unwrap();
    assert_eq!(compare.len(), 2, "1 and 10 kHz: {compare:?}");
    for run in compare {
        assert_eq!(run["controllers"], 11, "{run}");
        assert!(run["wall_s"].as_f64().unwrap() > 0.0, "{run}");
    }
}
