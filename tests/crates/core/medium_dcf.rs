//! The DCF emulator's rules, one at a time.

use stc_core::medium::airtime::{CW_MIN, DIFS, SIFS, SLOT};
use stc_core::medium::{
    AccessRecord, BackgroundConfig, Dcf, DcfConfig, Frame, Medium, MediumEvent, OfferError, StationId,
};
use stc_core::Nanos;

const US: Nanos = 1_000;
/// 56-byte message: 46 µs data PPDU; ACK 34 µs; ACK timeout 39 µs.
const PPDU_56: Nanos = 46 * US;
const ACK: Nanos = 34 * US;
const ACK_TIMEOUT: Nanos = 39 * US;

fn frame(tag: u64) -> Frame {
    Frame {
        tag,
        payload_bytes: 56,
        replace_key: None,
    }
}

fn keyed(tag: u64, key: u32) -> Frame {
    Frame {
        replace_key: Some(key),
        ..frame(tag)
    }
}

fn dcf(stations: u32, seed: u64) -> Dcf {
    Dcf::new(
        &DcfConfig {
            seed,
            ..Default::default()
        },
        stations,
    )
    .unwrap()
}

/// Everything until the medium has nothing left to do.
fn drain(m: &mut Dcf) -> Vec<MediumEvent> {
    let mut out = Vec::new();
    while let Some(t) = m.next_event() {
        m.advance(t, &mut out);
    }
    out
}

fn accesses(events: &[MediumEvent]) -> Vec<AccessRecord> {
    events
        .iter()
        .filter_map(|e| match e {
            MediumEvent::Access(r) => Some(*r),
            _ => None,
        })
        .collect()
}

fn delivered(events: &[MediumEvent]) -> Vec<(StationId, u64, Nanos, Nanos, u32)> {
    events
        .iter()
        .filter_map(|e| match *e {
            MediumEvent::Delivered {
                station,
                tag,
                offered_at,
                at,
                attempts,
            } => Some((station, tag, offered_at, at, attempts)),
            _ => None,
        })
        .collect()
}

#[test]
fn a_lone_station_times_every_step_of_the_exchange() {
    let mut m = dcf(1, 1);
    // Idle medium, no backoff left: immediate access at the first slot boundary (t = 0).
    m.offer(0, 0, frame(1));
    let ev = drain(&mut m);
    let end1 = PPDU_56 + SIFS + ACK; // 90 µs
    assert_eq!(
        ev,
        vec![
            MediumEvent::Access(AccessRecord {
                station: 0,
                tag: 1,
                start: 0,
                end: end1,
                collided: false,
                attempt: 1,
                payload_bytes: 56,
            }),
            MediumEvent::Delivered {
                station: 0,
                tag: 1,
                offered_at: 0,
                at: end1,
                attempts: 1
            },
        ]
    );
    // 1.001 ms: the post-backoff (≤ 15 slots after 90 + 28 µs) is long over, the medium has
    // been idle for more than DIFS: no backoff, but transmissions start on the slot grid
    // 118 µs + k·9 µs, so at 118 + 99·9 = 1009 µs.
    m.offer(1_001 * US, 0, frame(2));
    // A third frame arrives while the second is on the air: it queues, and after the
    // second's delivery waits DIFS and the post-backoff drawn then.
    let mut ev = Vec::new();
    m.advance(1_010 * US, &mut ev);
    m.offer(1_020 * US, 0, frame(3));
    ev.extend(drain(&mut m));
    let a = accesses(&ev);
    assert_eq!(a[0].start, 1_009 * US);
    assert_eq!(a[0].end, 1_009 * US + end1);
    let anchor = a[0].end + DIFS;
    let waited = a[1].start - anchor;
    assert!(
        waited >= 0 && waited % SLOT == 0 && waited / SLOT <= CW_MIN as Nanos,
        "{waited}"
    );
    assert_eq!(a[1].end, a[1].start + PPDU_56 + SIFS + ACK);
    let d = delivered(&ev);
    assert_eq!(d[1], (0, 3, 1_020 * US, a[1].end, 1));
    let s = m.stats().station(0).unwrap();
    assert_eq!((s.offered, s.accesses, s.deliveries, s.collisions), (3, 3, 3, 0));
    assert_eq!(
        s.access_delays_ns,
        vec![end1, 8 * US + end1, a[1].end - 1_020 * US]
    );
    assert_eq!(m.stats().busy_ns, 3 * end1);
}

#[test]
fn backoffs_are_uniform_over_the_contention_window() {
    // A frame offered while the medium is busy draws a counter in [0, 15]; over many seeds
    // every value appears, none outside, with the right mean.
    let mut seen = [0u32; 16];
    let mut sum = 0;
    let runs = 4_000;
    for seed in 0..runs {
        let mut m = dcf(2, seed);
        m.offer(0, 0, frame(1)); // on the air 0 … 90 µs
        let mut ev = Vec::new();
        m.advance(0, &mut ev);
        m.offer(10 * US, 1, frame(2)); // busy medium: backoff
        ev.extend(drain(&mut m));
        let a = accesses(&ev);
        let k = (a[1].start - (a[0].end + DIFS)) / SLOT;
        assert_eq!((a[1].start - (a[0].end + DIFS)) % SLOT, 0);
        seen[k as usize] += 1;
        sum += k;
    }
    assert!(seen.iter().all(|&c| c > 150), "{seen:?}");
    let mean = sum as f64 / runs as f64;
    assert!((mean - 7.5).abs() < 0.25, "{mean}");

    // Post-backoff: after a delivery the station draws a counter even with an empty queue.
    // A frame offered at the first boundary after the exchange (idle medium) waits what is
    // left of it; one offered 15 slots later finds it expired and goes at once.
    let end = PPDU_56 + SIFS + ACK;
    let mut waits = [0u32; 16];
    for seed in 0..2_000 {
        for (late, w) in [(0, &mut waits), (15 * SLOT, &mut [0u32; 16])] {
            let mut m = dcf(1, seed);
            m.offer(0, 0, frame(1));
            let mut ev = Vec::new();
            m.advance(end, &mut ev);
            m.offer(end + DIFS + late, 0, frame(2));
            ev.extend(drain(&mut m));
            let k = (accesses(&ev)[1].start - (end + DIFS)) / SLOT;
            if late == 0 {
                w[k as usize] += 1;
            } else {
                assert_eq!(k, 15, "expired post-backoff: immediate access");
            }
        }
    }
    assert!(waits.iter().all(|&c| c > 60), "{waits:?}");
}

#[test]
fn frames_offered_in_the_same_slot_collide_and_double_their_windows() {
    let mut max_retry_wait = 0;
    let mut second_retry_max = 0;
    for seed in 0..2_000 {
        let mut m = dcf(3, seed);
        // Two stations, both with an idle medium and no backoff, in the same slot
        // (0 < t ≤ 9 µs rounds both up to the boundary at 9 µs).
        m.offer(2 * US, 1, frame(10));
        m.offer(5 * US, 2, frame(20));
        let ev = drain(&mut m);
        let a = accesses(&ev);
        assert_eq!((a[0].start, a[1].start), (9 * US, 9 * US));
        assert!(a[0].collided && a[1].collided);
        assert_eq!((a[0].station, a[1].station), (1, 2), "same instant: by station");
        assert_eq!(a[0].end, 9 * US + PPDU_56 + ACK_TIMEOUT);
        // The first access after a collision of attempts k comes after DIFS and the smaller
        // of the two retry counters, drawn in [0, 31] after the first, [0, 63] after the
        // second.
        for j in 0..a.len().saturating_sub(2) {
            let (x, y, next) = (a[j], a[j + 1], a[j + 2]);
            if !(x.collided && x.start == y.start) {
                continue;
            }
            let waited = next.start - (x.end.max(y.end) + DIFS);
            assert_eq!(waited % SLOT, 0);
            let k = waited / SLOT;
            match x.attempt {
                1 => {
                    assert!(k <= 31, "{k}");
                    max_retry_wait = max_retry_wait.max(k);
                }
                2 => {
                    assert!(k <= 63, "{k}");
                    second_retry_max = second_retry_max.max(k);
                }
                _ => {}
            }
        }
        let d = delivered(&ev);
        assert_eq!(d.len(), 2);
        assert!(d.iter().all(|x| x.4 >= 2));
        let stats = m.stats().total();
        assert_eq!(stats.retries, stats.accesses - 2);
    }
    assert!(max_retry_wait > 15 && max_retry_wait <= 31, "{max_retry_wait}");
    assert!(
        second_retry_max > 31 && second_retry_max <= 63,
        "{second_retry_max}"
    );
}

#[test]
fn an_offer_at_an_instant_already_advanced_finds_the_medium_busy() {
    // Station 1's frame and station 2's both target the boundary at 0; if the medium was
    // advanced to 0 in between, station 1 is already on the air and station 2 backs off.
    let mut m = dcf(3, 5);
    m.offer(0, 1, frame(1));
    let mut ev = Vec::new();
    m.advance(0, &mut ev);
    m.offer(0, 2, frame(2));
    ev.extend(drain(&mut m));
    let a = accesses(&ev);
    assert!(!a[0].collided && a[1].start > a[0].end);
    assert_eq!(
        Dcf::new(&DcfConfig::default(), 2)
            .unwrap()
            .try_offer(-1, 0, frame(1)),
        Err(OfferError::InThePast { t: -1, bound: 0 })
    );
    assert!(matches!(
        Dcf::new(&DcfConfig::default(), 2)
            .unwrap()
            .try_offer(0, 2, frame(1)),
        Err(OfferError::NoSuchStation {
            station: 2,
            stations: 2
        })
    ));
}

#[test]
fn the_retry_limit_counts_attempts_and_drops() {
    // 40 stations offering at once with CW fixed at 1: collisions galore.
    for (limit, seed) in [(Some(3), 1), (Some(1), 2), (None, 3)] {
        let cfg = DcfConfig {
            cw_min: 1,
            cw_max: 1,
            retry_limit: limit,
            seed,
            ..Default::default()
        };
        let mut m = Dcf::new(&cfg, 40).unwrap();
        for s in 0..40 {
            m.offer(0, s, frame(s as u64));
        }
        let mut ev = Vec::new();
        // Without a limit 40 stations with CW = 1 still get through; bound the run anyway.
        while let Some(t) = m.next_event().filter(|&t| t < 10_000_000_000) {
            m.advance(t, &mut ev);
        }
        let a = accesses(&ev);
        let mut drops = 0;
        for e in &ev {
            let (station, tag, attempts, ok) = match *e {
                MediumEvent::Delivered {
                    station,
                    tag,
                    attempts,
                    ..
                } => (station, tag, attempts, true),
                MediumEvent::Dropped {
                    station,
                    tag,
                    attempts,
                    ..
                } => (station, tag, attempts, false),
                _ => continue,
            };
            let tries: Vec<_> = a
                .iter()
                .filter(|r| r.station == station && r.tag == tag)
                .collect();
            assert_eq!(tries.len() as u32, attempts);
            assert!(tries.iter().enumerate().all(|(i, r)| r.attempt == i as u32 + 1));
            assert_eq!(tries.last().unwrap().collided, !ok);
            assert!(tries[..tries.len() - 1].iter().all(|r| r.collided));
            if !ok {
                drops += 1;
                assert_eq!(Some(attempts), limit);
            } else if let Some(n) = limit {
                assert!(attempts <= n);
            }
        }
        let total = m.stats().total();
        assert_eq!(total.drops, drops);
        assert_eq!(total.deliveries + total.drops, 40, "{limit:?}");
        assert_eq!(total.accesses as usize, a.len());
        assert_eq!(total.collisions as usize, a.iter().filter(|r| r.collided).count());
        match limit {
            None => assert_eq!(drops, 0),
            Some(_) => assert!(drops > 0, "{limit:?}: CW = 1 with 40 stations must drop"),
        }
    }
}

#[test]
fn a_newer_frame_replaces_only_one_still_waiting() {
    let mut m = dcf(3, 9);
    m.offer(0, 1, keyed(1, 7)); // head, on the air at 0
    m.offer(US, 1, keyed(2, 7)); // waits behind the head: the head is not replaced
    m.offer(2 * US, 1, keyed(3, 7)); // replaces 2
    m.offer(3 * US, 1, keyed(4, 8)); // another key: waits
    m.offer(4 * US, 1, keyed(5, 7)); // replaces 3, in 3's place (before 4)
    m.offer(5 * US, 1, frame(6)); // no key: never replaced, never replaces
    m.offer(6 * US, 1, frame(7));
    let ev = drain(&mut m);
    let replaced: Vec<_> = ev
        .iter()
        .filter_map(|e| match *e {
            MediumEvent::Replaced {
                tag,
                offered_at,
                at,
                by_tag,
                ..
            } => Some((tag, offered_at, at, by_tag)),
            _ => None,
        })
        .collect();
    assert_eq!(replaced, vec![(2, US, 2 * US, 3), (3, 2 * US, 4 * US, 5)]);
    let order: Vec<u64> = delivered(&ev).iter().map(|d| d.1).collect();
    assert_eq!(order, vec![1, 5, 4, 6, 7]);
    assert_eq!(m.stats().station(1).unwrap().replaced, 2);

    // A head that is still contending (backing off, not yet on the air) is not replaced
    // either.
    let mut m = dcf(3, 9);
    m.offer(0, 0, frame(100)); // station 0 keeps the medium busy 0 … 90 µs
    m.advance(0, &mut Vec::new());
    m.offer(10 * US, 1, keyed(1, 7)); // busy: station 1's head backs off
    m.offer(20 * US, 1, keyed(2, 7)); // waits behind it
    m.offer(30 * US, 1, keyed(3, 7)); // replaces 2, not 1
    let ev = drain(&mut m);
    let order: Vec<u64> = delivered(&ev).iter().filter(|d| d.0 == 1).map(|d| d.1).collect();
    assert_eq!(order, vec![1, 3]);
    // After the head left, the new head is no longer replaceable: its key is free again.
    let mut m = dcf(2, 1);
    m.offer(0, 1, keyed(1, 7));
    m.offer(US, 1, keyed(2, 7));
    m.advance(PPDU_56 + SIFS + ACK, &mut Vec::new()); // 1 delivered; 2 is the head now
    m.offer(PPDU_56 + SIFS + ACK, 1, keyed(3, 7)); // must wait behind 2, not replace it
    let order: Vec<u64> = delivered(&drain(&mut m)).iter().map(|d| d.1).collect();
    assert_eq!(order, vec![2, 3]);
}

#[test]
fn background_stations_offer_what_was_asked() {
    let cfg = DcfConfig {
        background: vec![
            BackgroundConfig {
                rate_hz: 200.0,
                payload_bytes: 100,
            },
            BackgroundConfig {
                rate_hz: 50.0,
                payload_bytes: 1000,
            },
        ],
        seed: 4,
        ..Default::default()
    };
    let mut m = Dcf::new(&cfg, 1).unwrap();
    assert_eq!(m.background_ids(), 1..3);
    let horizon = 100_000_000_000; // 100 s
    let mut ev = Vec::new();
    m.advance(horizon, &mut ev);
    for (id, rate) in [(1, 200.0), (2, 50.0)] {
        let s = m.stats().station(id).unwrap();
        let expect = rate * 100.0;
        // Poisson: standard deviation √expect; 4.5 of them.
        let tol = 4.5 * f64::sqrt(expect);
        assert!(
            (s.offered as f64 - expect).abs() < tol,
            "station {id}: {} vs {expect}",
            s.offered
        );
        assert!(
            s.deliveries + 2 >= s.offered,
            "light load: all but the last delivered"
        );
        // Exponential gaps: the coefficient of variation of the offers' spacing is ≈ 1.
        let at: Vec<Nanos> = ev
            .iter()
            .filter_map(|e| match *e {
                MediumEvent::Delivered {
                    station, offered_at, ..
                } if station == id => Some(offered_at),
                _ => None,
            })
            .collect();
        let gaps: Vec<f64> = at.windows(2).map(|w| (w[1] - w[0]) as f64).collect();
        let mean = gaps.iter().sum::<f64>() / gaps.len() as f64;
        let var = gaps.iter().map(|g| (g - mean).powi(2)).sum::<f64>() / gaps.len() as f64;
        let cv = var.sqrt() / mean;
        assert!((cv - 1.0).abs() < 0.1, "station {id}: cv {cv}");
    }
    // Utilisation ≈ Σ rate × (data + SIFS + ACK) (busy time excludes DIFS and backoff).
    let util = m.stats().utilisation(horizon);
    let per = |bytes: u32| (m.data_ppdu(bytes) + SIFS + ACK) as f64 * 1e-9;
    let expect = 200.0 * per(100) + 50.0 * per(1000);
    assert!((util / expect - 1.0).abs() < 0.05, "{util} vs {expect}");
}

/// A mixed workload: 30 caller stations offering at pseudo-random instants (some with keys)
/// plus background traffic. `step` ≠ 0: advance in pieces of that size between offers.
fn workload(seed: u64, step: Option<Nanos>) -> (Vec<MediumEvent>, stc_core::medium::MediumStats) {
    let cfg = DcfConfig {
        background: vec![BackgroundConfig {
            rate_hz: 500.0,
            payload_bytes: 300,
        }],
        seed,
        ..Default::default()
    };
    let mut m = Dcf::new(&cfg, 30).unwrap();
    let mut out = Vec::new();
    // A fixed offer schedule (an LCG, independent of the medium's seed).
    let mut x: u64 = 12345;
    let mut t: Nanos = 0;
    for i in 0..3_000u64 {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        t += ((x >> 33) % 400_000) as Nanos; // mean gap 200 µs: a loaded channel
        let station = ((x >> 20) % 30) as StationId;
        let f = Frame {
            tag: i,
            payload_bytes: 20 + ((x >> 40) % 200) as u32,
            replace_key: (i % 3 == 0).then_some(station),
        };
        match step {
            None => {}
            Some(0) => m.advance(t - 1, &mut out),
            Some(s) => {
                let mut u = m.bound();
                while u + s < t {
                    u += s;
                    m.advance(u, &mut out);
                }
            }
        }
        m.offer(t, station, f);
    }
    // Background traffic never ends: run to one second after the last offer.
    let end = t + 1_000_000_000;
    while let Some(u) = m.next_event().filter(|&u| u <= end) {
        m.advance(u, &mut out);
    }
    m.advance(end, &mut out);
    assert!(
        (0..30).all(|s| m.queue_len(s) == 0),
        "the callers' queues drained"
    );
    (out, m.stats().clone())
}

#[test]
fn the_same_seed_gives_the_same_events_whatever_the_advance_pieces() {
    let (once, stats) = workload(7, None);
    assert!(
        accesses(&once).iter().any(|r| r.collided),
        "the workload must contend"
    );
    assert!(once.iter().any(|e| matches!(e, MediumEvent::Replaced { .. })));
    for step in [Some(0), Some(1_000), Some(9_000), Some(77_777)] {
        let (pieces, s) = workload(7, step);
        assert_eq!(pieces, once, "pieces {step:?}");
        assert_eq!(s, stats);
    }
    let (again, _) = workload(7, None);
    assert_eq!(again, once);
    let (other, _) = workload(8, None);
    assert_ne!(other, once, "another seed, another history");
    // Events come in time order, equal instants by station.
    assert!(once
        .windows(2)
        .all(|w| (w[0].at(), w[0].station()) <= (w[1].at(), w[1].station())));
    // The counts agree with the events.
    let total = stats.total();
    assert_eq!(total.accesses as usize, accesses(&once).len());
    assert_eq!(total.deliveries as usize, delivered(&once).len());
    assert_eq!(total.access_delays_ns.len() as u64, total.deliveries);
    let callers = stats.total_of(|s| s < 30);
    assert_eq!(callers.offered, 3_000);
    assert_eq!(
        callers.offered,
        callers.deliveries + callers.drops + callers.replaced
    );
}

#[test]
fn the_access_point_is_one_queue() {
    // 20 robots each get a command from the AP at the same instant: the AP sends them one
    // after another, each waiting for the previous: the last one's delay is ≈ 20 exchanges.
    let mut m = dcf(21, 2);
    for robot in 1..=20u32 {
        m.offer(0, stc_core::medium::ACCESS_POINT, keyed(robot as u64, robot));
    }
    let ev = drain(&mut m);
    let d = delivered(&ev);
    assert_eq!(d.len(), 20);
    assert!(d.iter().map(|x| x.1).eq(1..=20), "FIFO");
    assert!(accesses(&ev).iter().all(|r| !r.collided));
    // Each command starts DIFS + a post-backoff of 0 … 15 slots after the previous ends.
    let a = accesses(&ev);
    assert_eq!(a[0].start, 0);
    for w in a.windows(2) {
        let gap = w[1].start - w[0].end - DIFS;
        assert!(gap >= 0 && gap % SLOT == 0 && gap / SLOT <= 15, "{gap}");
    }
    for (k, x) in d.iter().enumerate() {
        assert_eq!(x.3, a[k].end);
        assert!(x.3 >= (k as Nanos + 1) * (PPDU_56 + SIFS + ACK) + k as Nanos * DIFS);
    }
    let s = m.stats().station(0).unwrap();
    assert_eq!(s.delay_p99(), Some(d[19].3));
    assert_eq!(s.delay_p50(), Some(d[9].3));
}
