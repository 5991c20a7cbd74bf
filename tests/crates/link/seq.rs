//! Per-stream sequence checking: gaps, late and duplicate frames, the window, restarts.

use proptest::prelude::*;
use stc_link::seq::{SeqCheck, SequenceChecker};

#[test]
fn in_order_stream_is_accepted_without_loss() {
    let mut c = SequenceChecker::new();
    for s in 1..=200 {
        assert_eq!(c.check(s), SeqCheck::Accept { missed: 0 });
    }
    assert_eq!(c.stats().accepted, 200);
    assert_eq!(c.stats().missing, 0);
    assert_eq!(c.stats().refused(), 0);
}

#[test]
fn a_gap_is_counted_then_a_late_arrival_is_refused_once() {
    let mut c = SequenceChecker::new();
    assert!(c.check(1).is_accepted());
    assert_eq!(c.check(4), SeqCheck::Accept { missed: 2 });
    assert_eq!(c.stats().missing, 2);
    assert_eq!(c.check(3), SeqCheck::Late);
    assert_eq!(c.stats().missing, 1);
    assert_eq!(c.check(3), SeqCheck::Duplicate);
    assert_eq!(c.check(4), SeqCheck::Duplicate);
    assert_eq!(c.check(1), SeqCheck::Duplicate);
    assert_eq!(c.check(2), SeqCheck::Late);
    assert_eq!(c.check(5), SeqCheck::Accept { missed: 0 });
    let s = c.stats();
    assert_eq!((s.accepted, s.missing, s.late, s.duplicate), (3, 0, 2, 3));
}

#[test]
fn first_frame_after_losses_counts_them() {
    let mut c = SequenceChecker::new();
    assert_eq!(c.check(3), SeqCheck::Accept { missed: 2 });
    assert_eq!(c.check(0), SeqCheck::Zero);
    assert_eq!(c.stats().zero, 1);
}

#[test]
fn frames_older_than_the_window_are_stale() {
    let mut c = SequenceChecker::new();
    assert!(c.check(1).is_accepted());
    assert_eq!(c.check(1000), SeqCheck::Accept { missed: 998 });
    assert_eq!(c.check(1000 - SequenceChecker::WINDOW), SeqCheck::Stale);
    assert_eq!(c.check(1000 - SequenceChecker::WINDOW + 1), SeqCheck::Late);
}

#[test]
fn restart_accepts_a_new_incarnation_from_one() {
    let mut c = SequenceChecker::new();
    for s in 1..=5 {
        c.check(s);
    }
    assert_eq!(c.check(1), SeqCheck::Duplicate);
    c.restart();
    assert_eq!(c.check(1), SeqCheck::Accept { missed: 0 });
    assert_eq!(c.stats().accepted, 6);
}

proptest! {
    /// Whatever the arrival order, losses and copies: no number is accepted twice, the
    /// accepted numbers increase, and every arrival is accounted for exactly once.
    #[test]
    fn never_accepts_a_number_twice(arrivals in proptest::collection::vec(0u64..300, 0..400)) {
        let mut c = SequenceChecker::new();
        let mut accepted = Vec::new();
        for &s in &arrivals {
            if c.check(s).is_accepted() {
                accepted.push(s);
            }
        }
        prop_assert!(accepted.windows(2).all(|w| w[0] < w[1]));
        let st = c.stats();
        prop_assert_eq!(st.accepted as usize, accepted.len());
        prop_assert_eq!((st.accepted + st.refused()) as usize, arrivals.len());
        // Missing = numbers below the newest that never arrived within the window's memory;
        // it can never exceed the numbers skipped.
        let newest = accepted.last().copied().unwrap_or(0);
        prop_assert!(st.missing <= newest);
    }

    /// A permutation of 1..=n with some numbers dropped and some repeated: every delivered
    /// number is acted on at most once, and the missing count is exact when the reordering
    /// stays within the window.
    #[test]
    fn counts_exact_losses_within_the_window(
        n in 1u64..200,
        drop_mask in proptest::collection::vec(any::<bool>(), 200),
        dup_mask in proptest::collection::vec(any::<bool>(), 200),
    ) {
        let mut c = SequenceChecker::new();
        let mut delivered = 0u64;
        let mut acted = std::collections::BTreeSet::new();
        for s in 1..=n {
            if drop_mask[s as usize] {
                continue;
            }
            delivered += 1;
            for _ in 0..(1 + dup_mask[s as usize] as u32) {
                if c.check(s).is_accepted() {
                    prop_assert!(acted.insert(s), "acted on {} twice", s);
                }
            }
        }
        prop_assert_eq!(acted.len() as u64, delivered);
        let newest = acted.last().copied().unwrap_or(0);
        let dropped_below_newest = (1..newest).filter(|&s| drop_mask[s as usize]).count() as u64;
        prop_assert_eq!(c.stats().missing, dropped_below_newest);
    }
}
