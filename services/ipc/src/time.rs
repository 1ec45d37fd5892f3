//! The monotonic clock in nanoseconds and absolute-deadline pacing.
//!
//! Realtime ticks are paced with `clock_nanosleep(TIMER_ABSTIME)` on `CLOCK_MONOTONIC` up to
//! a margin before the deadline, then a short spin, after lowering the timer slack to 1 ns
//! (the Linux default of 50 µs would make every sleep up to 50 µs late). iceoryx2 WaitSet
//! timers are not used: on Linux they round to whole milliseconds.

/// Nanoseconds on `CLOCK_MONOTONIC` (vDSO: no system call).
#[inline]
pub fn now_nanos() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid out-pointer; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// CPU time this process has used so far [ns] (user + system, all threads).
pub fn process_cpu_nanos() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: as above.
    unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Lowers this thread's timer slack to 1 ns so absolute sleeps wake on time.
pub fn set_low_timer_slack() {
    // SAFETY: PR_SET_TIMERSLACK takes an integer argument and touches no memory.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0) };
}

/// Sleeps until `deadline_nanos` on the monotonic clock: an absolute sleep to `spin_nanos`
/// before it, then a spin with `yield_now`. Returns at once if the deadline has passed.
pub fn sleep_until(deadline_nanos: u64, spin_nanos: u64) {
    let wake = deadline_nanos.saturating_sub(spin_nanos);
    if now_nanos() < wake {
        let ts = libc::timespec {
            tv_sec: (wake / 1_000_000_000) as libc::time_t,
            tv_nsec: (wake % 1_000_000_000) as libc::c_long,
        };
        // SAFETY: `ts` is valid; a null remainder is allowed with TIMER_ABSTIME.
        // An EINTR return just ends the sleep early; the spin below covers the rest.
        unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
    }
    while now_nanos() < deadline_nanos {
        std::thread::yield_now();
    }
}

/// Locks all current and future pages in RAM (`mlockall`), so a page fault never stalls a
/// tick. Needs CAP_IPC_LOCK or a large enough RLIMIT_MEMLOCK.
pub fn lock_memory() -> std::io::Result<()> {
    // SAFETY: mlockall takes flags only.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Pins the calling thread to one CPU.
pub fn pin_to_cpu(cpu: usize) -> std::io::Result<()> {
    // SAFETY: cpu_set_t is plain data; CPU_SET writes within it for cpu < CPU_SETSIZE.
    unsafe {
        if cpu >= libc::CPU_SETSIZE as usize {
            return Err(std::io::Error::from_raw_os_error(libc::EINVAL));
        }
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0 {
            Ok(())
        } else {
            Err(std::io::Error::last_os_error())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sleep_until_never_wakes_early() {
        set_low_timer_slack();
        for delay in [0u64, 50_000, 300_000] {
            let deadline = now_nanos() + delay;
            sleep_until(deadline, 20_000);
            assert!(now_nanos() >= deadline);
        }
    }
}
