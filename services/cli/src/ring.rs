//! The raw iceoryx2 ring that `balance bench` measures as its baseline: three processes pass
//! one 72-byte token around (0 → 1 → 2 → 0) with the same ports, wait strategies and pacing
//! as the graph, but no simulation, noise or control. Whatever the graph costs beyond this
//! ring is our code's.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use balance_ipc::{signal, time, Graph, Waiter, Wake};
use balance_plant::LatencyHistogram;
use balance_types::config::{WaitConfig, WaitStrategy};
use balance_types::Domain;
use clap::Args;
use iceoryx2::prelude::ZeroCopySend;

/// The token: a sequence number and padding to the size DESIGN.md's ring measured.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("balance::bench::RingToken")]
pub struct RingToken {
    pub seq: u64,
    pub payload: [f64; 8],
}

#[derive(Args, Debug)]
pub struct RingArgs {
    #[arg(long)]
    pub domain: Domain,
    /// Position in the ring: 0 drives and measures, 1 and 2 relay.
    #[arg(long)]
    pub index: usize,
    /// Round trips to make.
    #[arg(long)]
    pub count: u64,
    /// Pace round trips at this rate; 0 = as fast as possible.
    #[arg(long, default_value_t = 0.0)]
    pub rate_hz: f64,
    #[arg(long, default_value = "hybrid")]
    pub wait: WaitStrategy,
    #[arg(long, default_value_t = 100)]
    pub spin_us: u32,
    /// Fraction of a paced period within which the token must be back.
    #[arg(long, default_value_t = 0.8)]
    pub deadline_fraction: f64,
    /// Where the driver writes its result (JSON).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

fn ring_service(i: usize) -> (String, String) {
    (format!("bench/ring/{i}"), format!("bench/ring/{i}/ready"))
}

pub fn ring(args: RingArgs) -> Result<ExitCode> {
    signal::install();
    time::set_low_timer_slack();
    let graph = Graph::join(&args.domain, &format!("ring-{}", args.index))?;
    let (in_name, in_ready) = ring_service(args.index);
    let (out_name, out_ready) = ring_service((args.index + 1) % 3);
    let input = graph.subscriber::<RingToken>(&in_name, Some(&in_ready))?;
    let output = graph.publisher::<RingToken>(&out_name, &out_ready)?;
    let wait = WaitConfig {
        strategy: args.wait,
        spin_us: args.spin_us,
    };
    let waiter = Waiter::new(wait);
    if args.index != 0 {
        loop {
            match waiter.wait(&input, u64::MAX, || input.try_recv().transpose()) {
                Wake::Ready(t) => {
                    let t = t?;
                    output.send(t)?;
                    if t.seq == u64::MAX {
                        break;
                    }
                }
                Wake::Timeout => {}
                Wake::Stop => break,
            }
        }
        return Ok(ExitCode::SUCCESS);
    }

    // The driver: wait until both relays answer, then measure.
    let token = |seq| RingToken {
        seq,
        payload: [0.0; 8],
    };
    let probe_deadline = time::now_nanos() + 20_000_000_000;
    let mut probe = 0u64;
    loop {
        output.send(token(1 << 62 | probe))?;
        let until = time::now_nanos() + 50_000_000;
        if let Wake::Ready(_) = waiter.wait(&input, until, || input.try_recv().ok().flatten()) {
            break;
        }
        probe += 1;
        anyhow::ensure!(
            time::now_nanos() < probe_deadline,
            "ring relays did not answer within 20 s"
        );
    }
    while input.try_recv()?.is_some() {}

    let period = if args.rate_hz > 0.0 {
        (1e9 / args.rate_hz) as u64
    } else {
        0
    };
    let deadline_nanos = (period as f64 * args.deadline_fraction) as u64;
    let pacing_spin = match args.wait {
        WaitStrategy::Event => 0,
        WaitStrategy::Hybrid => (args.spin_us as u64 * 1000).min(period / 2),
        WaitStrategy::Spin => period,
    };
    let mut hist = LatencyHistogram::default();
    let mut misses = 0u64;
    let cpu0 = time::process_cpu_nanos();
    let start = time::now_nanos();
    for k in 0..args.count {
        if period > 0 {
            time::sleep_until(start + k * period, pacing_spin);
        }
        let sent = time::now_nanos();
        output.send(token(k))?;
        let deadline = if period > 0 {
            start + k * period + deadline_nanos
        } else {
            u64::MAX
        };
        loop {
            match waiter.wait(&input, deadline, || input.try_recv().ok().flatten()) {
                Wake::Ready(t) if t.seq == k => break,
                Wake::Ready(_) => {}
                Wake::Timeout => {
                    misses += 1;
                    // Keep waiting for this token so the next round starts clean.
                    match waiter.wait(&input, time::now_nanos() + 1_000_000_000, || {
                        input.try_recv().ok().flatten().filter(|t| t.seq == k)
                    }) {
                        Wake::Ready(_) => break,
                        _ => anyhow::bail!("ring token {k} lost"),
                    }
                }
                Wake::Stop => return Ok(ExitCode::FAILURE),
            }
        }
        hist.record(time::now_nanos() - sent);
    }
    let wall = time::now_nanos() - start;
    let cpu = time::process_cpu_nanos() - cpu0;
    output.send(token(u64::MAX))?;
    let _ = waiter.wait(&input, time::now_nanos() + 1_000_000_000, || {
        input.try_recv().ok().flatten()
    });
    let result = serde_json::json!({
        "round_trips": args.count,
        "round_trips_per_s": args.count as f64 / (wall as f64 * 1e-9),
        "deadline_misses": misses,
        "latency": hist.summary(),
        "driver_cpu_share": cpu as f64 / wall as f64,
        "wall_time_s": wall as f64 * 1e-9,
    });
    match &args.out {
        Some(path) => std::fs::write(path, result.to_string())?,
        None => println!("{result}"),
    }
    Ok(ExitCode::SUCCESS)
}
