//! Sequence tracking per stream: which ticks arrived, which came again (the plant re-sends a
//! state it waits on, controllers answer repeats with the same command), and which never
//! arrived. A missing tick is a sample the logger lost, or one its sender never sent (a
//! controller that joined late, restarted or fell behind); either way the recording lacks
//! it, so it is counted and reported, never hidden.

use serde::Serialize;

/// What one received sequence number means for its stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Seen {
    /// The first sample of the stream, or the next one in order.
    New,
    /// A new sample after a hole: ticks `from..=to` are missing.
    AfterGap { from: u64, to: u64 },
    /// A sequence number already seen (or older than the last one): not logged again.
    Repeat,
}

/// Counters of one stream (serialised into the logger's stats).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct SeqTracker {
    /// Distinct sequence numbers received.
    pub received: u64,
    /// Samples whose sequence number had been seen before.
    pub repeats: u64,
    /// Ticks between the first and the last received one that never arrived.
    pub missing: u64,
    /// Number of holes (runs of missing ticks).
    pub gaps: u64,
    pub first_seq: Option<u64>,
    pub last_seq: Option<u64>,
}

impl SeqTracker {
    pub fn observe(&mut self, seq: u64) -> Seen {
        match self.last_seq {
            None => {
                self.first_seq = Some(seq);
            }
            Some(last) if seq <= last => {
                self.repeats += 1;
                return Seen::Repeat;
            }
            Some(last) if seq > last + 1 => {
                self.received += 1;
                self.missing += seq - last - 1;
                self.gaps += 1;
                self.last_seq = Some(seq);
                return Seen::AfterGap {
                    from: last + 1,
                    to: seq - 1,
                };
            }
            Some(_) => {}
        }
        self.received += 1;
        self.last_seq = Some(seq);
        Seen::New
    }

    /// Whether the stream has reached tick `seq`.
    pub fn reached(&self, seq: u64) -> bool {
        self.last_seq.is_some_and(|last| last >= seq)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Counters after a sequence: (received, repeats, missing, gaps).
    type Counts = (u64, u64, u64, u64);

    /// Each case: the sequence numbers received, what the last one means, and the counters
    /// after all of them.
    #[test]
    fn sequences() {
        let cases: &[(&[u64], Seen, Counts)] = &[
            (&[0], Seen::New, (1, 0, 0, 0)),
            (&[5], Seen::New, (1, 0, 0, 0)),
            (&[0, 1, 2, 3], Seen::New, (4, 0, 0, 0)),
            (&[0, 1, 1, 1], Seen::Repeat, (2, 2, 0, 0)),
            (&[0, 1, 4], Seen::AfterGap { from: 2, to: 3 }, (3, 0, 2, 1)),
            (&[0, 2, 3, 7, 8], Seen::New, (5, 0, 4, 2)),
            (&[3, 2], Seen::Repeat, (1, 1, 0, 0)),
            (&[10, 11, 5, 12], Seen::New, (3, 1, 0, 0)),
        ];
        for (seqs, last, (received, repeats, missing, gaps)) in cases {
            let mut t = SeqTracker::default();
            let mut seen = Seen::New;
            for s in *seqs {
                seen = t.observe(*s);
            }
            assert_eq!(seen, *last, "{seqs:?}");
            assert_eq!(
                (t.received, t.repeats, t.missing, t.gaps),
                (*received, *repeats, *missing, *gaps),
                "{seqs:?}"
            );
            assert_eq!(t.first_seq, seqs.first().copied());
            assert!(t.reached(*seqs.iter().max().unwrap()));
        }
    }
}
