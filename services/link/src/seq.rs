//! Per-stream sequence checking: every frame a sender puts on one key expression carries
//! `stream_seq` = 1, 2, 3, … ([`crate::wire::Envelope::stream_seq`]). The receiver accepts a
//! frame only if its number is higher than every number accepted before, so no frame is ever
//! acted on twice, and it counts what the numbers reveal: frames missing (a gap), frames that
//! arrived after a later one (late) and second copies (duplicates).

/// What the checker decided about one sequence number.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeqCheck {
    /// Newer than everything accepted so far: act on it. `missed` frames were skipped
    /// (0 when it is the next one expected).
    Accept {
        /// Numbers skipped between the previous accepted frame and this one.
        missed: u64,
    },
    /// Older than the newest accepted frame, and not seen before: it was counted missing and
    /// arrived late. Refused.
    Late,
    /// Seen (accepted or refused as late) before. Refused.
    Duplicate,
    /// So much older than the newest accepted frame that the checker no longer remembers
    /// whether it saw it ([`SequenceChecker::WINDOW`]). Refused.
    Stale,
    /// Sequence number 0, which no sender uses. Refused.
    Zero,
}

impl SeqCheck {
    /// True if the frame is to be acted on.
    pub fn is_accepted(&self) -> bool {
        matches!(self, SeqCheck::Accept { .. })
    }
}

/// The counts of one stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SeqStats {
    /// Frames accepted.
    pub accepted: u64,
    /// Numbers skipped and not (yet) seen: frames lost, or still to come late.
    pub missing: u64,
    /// Frames that arrived after a later one (refused).
    pub late: u64,
    /// Second copies (refused).
    pub duplicate: u64,
    /// Frames too old to classify (refused).
    pub stale: u64,
    /// Frames numbered 0 (refused).
    pub zero: u64,
}

impl SeqStats {
    /// Frames refused, whatever the reason.
    pub fn refused(&self) -> u64 {
        self.late + self.duplicate + self.stale + self.zero
    }
}

/// The receiving end of one stream (one sender on one key expression).
#[derive(Debug, Clone, Default)]
pub struct SequenceChecker {
    /// The newest accepted number (0: none yet).
    newest: u64,
    /// Bit `i` set: number `newest - i` was seen (bit 0 is `newest` itself).
    seen: u64,
    stats: SeqStats,
}

impl SequenceChecker {
    /// How far back (in sequence numbers) late frames and duplicates are told apart.
    pub const WINDOW: u64 = 64;

    /// A checker that has seen nothing: the first frame expected is number 1.
    pub fn new() -> Self {
        Self::default()
    }

    /// Checks one sequence number and records it.
    pub fn check(&mut self, seq: u64) -> SeqCheck {
        if seq == 0 {
            self.stats.zero += 1;
            return SeqCheck::Zero;
        }
        if seq > self.newest {
            let missed = seq - self.newest - 1;
            let shift = seq - self.newest;
            self.seen = if shift >= Self::WINDOW {
                0
            } else {
                self.seen << shift
            };
            self.seen |= 1;
            self.newest = seq;
            self.stats.accepted += 1;
            self.stats.missing += missed;
            return SeqCheck::Accept { missed };
        }
        let back = self.newest - seq;
        if back >= Self::WINDOW {
            self.stats.stale += 1;
            return SeqCheck::Stale;
        }
        let bit = 1u64 << back;
        if self.seen & bit != 0 {
            self.stats.duplicate += 1;
            SeqCheck::Duplicate
        } else {
            self.seen |= bit;
            self.stats.late += 1;
            self.stats.missing = self.stats.missing.saturating_sub(1);
            SeqCheck::Late
        }
    }

    /// The newest accepted sequence number (0 if none).
    pub fn newest(&self) -> u64 {
        self.newest
    }

    /// The counts so far.
    pub fn stats(&self) -> SeqStats {
        self.stats
    }

    /// Forgets the stream (a new sender incarnation starts again at 1); the counts are kept.
    pub fn restart(&mut self) {
        self.newest = 0;
        self.seen = 0;
    }
}
