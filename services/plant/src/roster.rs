//! The plant's view of which controllers exist: every valid command updates its sender's
//! entry; an entry that has sent nothing for the liveness window (wall-clock time on the
//! monotonic clock, so that a shadow controller a few hundred ticks behind in a fast lockstep
//! run is still alive) is gone. Fixed capacity
//! (one slot per possible publisher), so the tick loop never allocates for it.

use balance_types::services::MAX_CONTROLLERS;
use balance_types::{Command, ControllerName};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Entry {
    pub name: ControllerName,
    pub pid: u32,
    /// The tick of the newest command received from it.
    pub last_seq: u64,
    /// That command's torque [N·m], as requested.
    pub last_torque_nm: f64,
    /// When any command of it last arrived [monotonic ns].
    pub last_seen_nanos: u64,
}

/// What recording a command changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Recorded {
    Known,
    Joined,
    /// Every slot is taken: the command is counted and otherwise ignored.
    Full,
    /// Another live process already holds this name: the command is an impostor's.
    Impostor,
}

#[derive(Debug, Clone)]
pub struct Roster {
    entries: [Option<Entry>; MAX_CONTROLLERS],
    liveness_nanos: u64,
}

impl Roster {
    pub fn new(liveness_nanos: u64) -> Self {
        Self {
            entries: [None; MAX_CONTROLLERS],
            liveness_nanos: liveness_nanos.max(1),
        }
    }

    /// Notes a valid command. A name that reappears with another pid takes over its entry
    /// if the old process is gone (a restart); while it lives, the newcomer is an impostor.
    pub fn record(
        &mut self,
        c: &Command,
        now_nanos: u64,
        process_exists: impl Fn(u32) -> bool,
    ) -> Recorded {
        if let Some(e) = self
            .entries
            .iter_mut()
            .flatten()
            .find(|e| e.name == c.controller)
        {
            if e.pid != c.pid && process_exists(e.pid) {
                return Recorded::Impostor;
            }
            e.pid = c.pid;
            e.last_seen_nanos = now_nanos;
            e.last_seq = e.last_seq.max(c.seq);
            if e.last_seq == c.seq {
                e.last_torque_nm = c.torque_nm;
            }
            return Recorded::Known;
        }
        match self.entries.iter_mut().find(|e| e.is_none()) {
            Some(slot) => {
                *slot = Some(Entry {
                    name: c.controller,
                    pid: c.pid,
                    last_seq: c.seq,
                    last_torque_nm: c.torque_nm,
                    last_seen_nanos: now_nanos,
                });
                Recorded::Joined
            }
            None => Recorded::Full,
        }
    }

    pub fn get(&self, name: &ControllerName) -> Option<&Entry> {
        self.entries.iter().flatten().find(|e| &e.name == name)
    }

    /// Whether `name` is in the roster (see [`Roster::expire`] for how it leaves).
    pub fn alive(&self, name: &ControllerName) -> bool {
        self.get(name).is_some()
    }

    /// Removes the entries that are gone: silent for longer than the liveness window with
    /// their process gone (exited or killed), or silent for ten windows whatever the process
    /// does (hung). A live process that is merely slow — a shadow controller descheduled on a
    /// loaded machine, or behind in a fast lockstep run — stays. The process is probed only
    /// for entries past the window. Calls `left` for each removed entry.
    pub fn expire(
        &mut self,
        now: u64,
        process_exists: impl Fn(u32) -> bool,
        mut left: impl FnMut(&Entry),
    ) {
        for slot in self.entries.iter_mut() {
            if let Some(e) = slot {
                let silent = now.saturating_sub(e.last_seen_nanos);
                let gone = silent > self.liveness_nanos.saturating_mul(10)
                    || (silent > self.liveness_nanos && !process_exists(e.pid));
                if gone {
                    left(e);
                    *slot = None;
                }
            }
        }
    }

    /// Live entries, sorted by name (for status).
    pub fn entries(&self) -> Vec<Entry> {
        let mut v: Vec<Entry> = self.entries.iter().flatten().copied().collect();
        v.sort_by_key(|e| e.name);
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cmd(name: &str, seq: u64) -> Command {
        Command {
            seq,
            torque_nm: seq as f64,
            controller: ControllerName::new(name).unwrap(),
            pid: 7,
            _reserved: 0,
        }
    }

    #[test]
    fn join_track_expire_and_capacity() {
        let mut r = Roster::new(10);
        let alive = |_| true;
        assert_eq!(r.record(&cmd("a", 1), 1, alive), Recorded::Joined);
        assert_eq!(r.record(&cmd("a", 2), 2, alive), Recorded::Known);
        assert_eq!(
            r.record(&cmd("a", 1), 1, alive),
            Recorded::Known,
            "an old repeat"
        );
        let impostor = Command {
            pid: 8,
            ..cmd("a", 3)
        };
        assert_eq!(
            r.record(&impostor, 3, alive),
            Recorded::Impostor,
            "the first owner lives"
        );
        assert_eq!(
            r.record(&impostor, 3, |pid| pid != 7),
            Recorded::Known,
            "a restart takes over"
        );
        assert_eq!(
            r.record(&cmd("a", 2), 3, |pid| pid != 7),
            Recorded::Impostor,
            "pid 7 is now the stranger"
        );
        let mut r = Roster::new(10);
        r.record(&cmd("a", 1), 1, alive);
        r.record(&cmd("a", 2), 2, alive);
        let a = ControllerName::new("a").unwrap();
        assert_eq!(r.get(&a).unwrap().last_seq, 2);
        assert_eq!(r.get(&a).unwrap().last_torque_nm, 2.0);
        // Seen last at 2 ns with a window of 10 ns: a live process stays for ten windows, a
        // dead one leaves after one.
        let mut gone = Vec::new();
        r.expire(13, |_| true, |e| gone.push(e.name));
        assert!(gone.is_empty() && r.alive(&a), "slow but alive");
        r.expire(12, |_| false, |e| gone.push(e.name));
        assert!(gone.is_empty(), "within the window");
        r.expire(103, |_| true, |e| gone.push(e.name));
        assert_eq!(gone, vec![a], "hung for ten windows");
        r.record(&cmd("a", 3), 200, |_| true);
        gone.clear();
        r.expire(211, |_| false, |e| gone.push(e.name));
        assert_eq!(gone, vec![a]);
        assert!(r.get(&a).is_none());
        for i in 0..MAX_CONTROLLERS {
            assert_eq!(
                r.record(&cmd(&format!("c{i}"), 20), 20, alive),
                Recorded::Joined
            );
        }
        assert_eq!(
            r.record(&cmd("one-too-many", 20), 20, alive),
            Recorded::Full
        );
        let names: Vec<String> = r.entries().iter().map(|e| e.name.to_string()).collect();
        let mut sorted = names.clone();
        sorted.sort();
        assert_eq!(names, sorted);
    }
}
