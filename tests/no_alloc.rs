//! "No allocation per tick": the real plant, sensor-noise and controller loops run in
//! threads of this process (each with its own iceoryx2 node, as in separate processes) under
//! a counting global allocator. Two lockstep runs differ only in length; every allocation of
//! set-up and tear-down happens in both, so the difference is what the extra ticks allocated.
//!
//! iceoryx2 0.10 itself allocates once per `Publisher::loan_uninit` (a 48-byte reference-
//! counted shared state for the sample, `sample_mut_uninit.rs`, found with a backtrace from
//! this allocator), and a tick has three sends (state, measurement, command). So a tick costs
//! exactly three allocations, all inside iceoryx2; the test proves our loops add none.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations_of_run(ticks: u64) -> u64 {
    let domain =
        balance_types::Domain::new(&format!("t-alloc-{}-{ticks}", std::process::id())).unwrap();
    let mut config = balance_types::Config::default_config();
    config.run.mode = balance_types::config::Mode::Lockstep;
    config.run.duration_s = Some(ticks as f64 / config.run.rate_hz);
    // The one controller this test runs; the plant waits for every configured one at start.
    config.controllers.truncate(1);
    config.plant.fallback_controller = None;
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    std::thread::scope(|s| {
        let (d, c) = (&domain, &config);
        s.spawn(move || {
            let sensor = balance_sensor_noise::Sensor::new(c.sensor, c.run.seed);
            balance_sensor_noise::run(d, sensor, c.sensor_wait()).unwrap();
        });
        s.spawn(move || {
            let entry = &c.controllers[0];
            let controller = balance_controller::build(entry, c).unwrap();
            balance_controller::node::run(
                d,
                entry.name,
                controller,
                c.controller_wait(entry),
                None,
                None,
            )
            .unwrap();
        });
        let summary = balance_plant::run(c, d, &balance_plant::PlantOptions::default()).unwrap();
        assert_eq!(summary.ticks, ticks);
        assert!(!summary.fell);
    });
    let after = ALLOCATIONS.load(Ordering::SeqCst);
    balance_ipc::clean::clean_domain(&domain).unwrap();
    after - before
}

#[test]
fn ticks_do_not_allocate() {
    const EXTRA_TICKS: u64 = 200_000;
    const ICEORYX_PER_TICK: u64 = 3;
    // Set-up and tear-down wait for peers, and how often they poll depends on the machine's
    // load: one run's total varies by a few thousand (measured here: 139 000–144 000 for the
    // short run, and CI once saw the short run low and the long one high, 7 000 apart). The
    // fewest of three runs is the one with the least waiting, and the extra ticks are many
    // enough that the slack below is a tenth of one allocation per tick.
    let fewest = |ticks| (0..3).map(|_| allocations_of_run(ticks)).min().unwrap();
    let short = fewest(1_000);
    let long = fewest(1_000 + EXTRA_TICKS);
    let extra = long.saturating_sub(short);
    let slack = EXTRA_TICKS / 10;
    let allowed = ICEORYX_PER_TICK * EXTRA_TICKS + slack;
    assert!(
        extra <= allowed,
        "{EXTRA_TICKS} extra ticks allocated {extra} times, more than iceoryx2's {ICEORYX_PER_TICK} per tick and {slack} of set-up noise (short run: {short}, long: {long})"
    );
    // And the count is not vacuous: the three sends per tick are seen.
    assert!(
        extra >= ICEORYX_PER_TICK * EXTRA_TICKS - slack,
        "{EXTRA_TICKS} extra ticks allocated only {extra} times: is the allocator counting? (short run: {short}, long: {long})"
    );
}
