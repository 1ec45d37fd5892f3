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

/// The CPUs this process may run on (its affinity mask), in increasing order.
pub fn allowed_cpus() -> std::io::Result<Vec<usize>> {
    // SAFETY: cpu_set_t is plain data; sched_getaffinity writes at most its size, and
    // CPU_ISSET reads within it for cpu < CPU_SETSIZE.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        Ok((0..libc::CPU_SETSIZE as usize)
            .filter(|&cpu| libc::CPU_ISSET(cpu, &set))
            .collect())
    }
}

/// The affinity mask of `cpus`.
pub fn cpu_set(cpus: &[usize]) -> std::io::Result<libc::cpu_set_t> {
    // SAFETY: cpu_set_t is plain data; CPU_SET writes within it for cpu < CPU_SETSIZE.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for &cpu in cpus {
            if cpu >= libc::CPU_SETSIZE as usize {
                return Err(std::io::Error::from_raw_os_error(libc::EINVAL));
            }
            libc::CPU_SET(cpu, &mut set);
        }
        Ok(set)
    }
}

/// Sets the affinity of thread `tid` (0: the calling one) to `set`. One system call and no
/// allocation, so a forked child may call it before `exec`.
pub fn set_affinity(tid: libc::pid_t, set: &libc::cpu_set_t) -> std::io::Result<()> {
    // SAFETY: `set` lives across the call; the size passed is its own.
    if unsafe { libc::sched_setaffinity(tid, std::mem::size_of::<libc::cpu_set_t>(), set) } == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Pins every thread of this process to `cpus`; threads it starts later inherit the mask.
pub fn pin_process(cpus: &[usize]) -> std::io::Result<()> {
    let set = cpu_set(cpus)?;
    // The calling thread first: if the process has no /proc, it is at least pinned.
    set_affinity(0, &set)?;
    if let Ok(tasks) = std::fs::read_dir("/proc/self/task") {
        for tid in tasks
            .flatten()
            .filter_map(|t| t.file_name().to_str()?.parse().ok())
        {
            // A thread that ended since the listing is no error.
            match set_affinity(tid, &set) {
                Err(e) if e.raw_os_error() == Some(libc::ESRCH) => {}
                other => other?,
            }
        }
    }
    Ok(())
}

/// Where the realtime loop runs (`run.loop_cpu`): the plant, the sensor-noise process and
/// the active controller on `loop_cpus`, the logger and the shadow controllers on
/// `other_cpus`, so that a tick's three hand-offs stay on one CPU and nothing else competes
/// for it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Placement {
    pub loop_cpus: Vec<usize>,
    pub other_cpus: Vec<usize>,
}

impl Placement {
    /// Checks `run.loop_cpu` and `run.other_cpus` against the CPUs `allowed` to this process;
    /// empty `other_cpus` means every allowed CPU but the loop's. The error names the field.
    pub fn resolve(
        loop_cpu: usize,
        other_cpus: &[usize],
        allowed: &[usize],
    ) -> Result<Self, String> {
        let list = |cpus: &[usize]| {
            cpus.iter()
                .map(|c| c.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        };
        if !allowed.contains(&loop_cpu) {
            return Err(format!(
                "run.loop_cpu = {loop_cpu} is not a CPU this process may use (CPUs {}); pick one of them",
                list(allowed)
            ));
        }
        if let Some(bad) = other_cpus.iter().find(|c| !allowed.contains(c)) {
            return Err(format!(
                "run.other_cpus contains {bad}, not a CPU this process may use (CPUs {}); pick from them",
                list(allowed)
            ));
        }
        let other_cpus: Vec<usize> = if other_cpus.is_empty() {
            allowed.iter().copied().filter(|&c| c != loop_cpu).collect()
        } else {
            other_cpus.to_vec()
        };
        if other_cpus.is_empty() {
            return Err(format!(
                "run.loop_cpu = {loop_cpu} leaves no CPU for the logger and the shadow controllers (this process may use CPUs {} only); remove run.loop_cpu",
                list(allowed)
            ));
        }
        Ok(Self {
            loop_cpus: vec![loop_cpu],
            other_cpus,
        })
    }

    /// Pins this process to the loop's CPUs or to the others.
    pub fn place(&self, in_loop: bool) -> std::io::Result<()> {
        pin_process(if in_loop {
            &self.loop_cpus
        } else {
            &self.other_cpus
        })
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

    #[test]
    fn a_placement_is_the_loop_cpu_and_by_default_every_other_allowed_one() {
        let p = Placement::resolve(1, &[], &[0, 1, 2]).unwrap();
        assert_eq!((p.loop_cpus, p.other_cpus), (vec![1], vec![0, 2]));
        let p = Placement::resolve(2, &[0], &[0, 1, 2]).unwrap();
        assert_eq!((p.loop_cpus, p.other_cpus), (vec![2], vec![0]));
    }

    #[test]
    fn a_placement_outside_the_allowed_cpus_is_refused_with_the_field_named() {
        let e = Placement::resolve(4, &[], &[0, 1]).unwrap_err();
        assert!(
            e.contains("run.loop_cpu = 4") && e.contains("CPUs 0, 1"),
            "{e}"
        );
        let e = Placement::resolve(1, &[3], &[0, 1]).unwrap_err();
        assert!(e.contains("run.other_cpus contains 3"), "{e}");
        let e = Placement::resolve(0, &[], &[0]).unwrap_err();
        assert!(
            e.contains("leaves no CPU") && e.contains("remove run.loop_cpu"),
            "{e}"
        );
    }

    #[test]
    fn pinning_the_process_moves_every_thread_and_can_be_undone() {
        let allowed = allowed_cpus().unwrap();
        assert!(!allowed.is_empty());
        let (tx, rx) = std::sync::mpsc::channel::<()>();
        let (back, seen) = std::sync::mpsc::channel();
        let worker = std::thread::spawn(move || {
            rx.recv().unwrap();
            back.send(allowed_cpus().unwrap()).unwrap();
        });
        let last = *allowed.last().unwrap();
        pin_process(&[last]).unwrap();
        assert_eq!(allowed_cpus().unwrap(), vec![last]);
        tx.send(()).unwrap();
        assert_eq!(
            seen.recv().unwrap(),
            vec![last],
            "a thread started before the pin moves too"
        );
        worker.join().unwrap();
        pin_process(&allowed).unwrap();
        assert_eq!(allowed_cpus().unwrap(), allowed);
    }
}
