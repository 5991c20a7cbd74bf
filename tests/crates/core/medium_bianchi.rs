//! The DCF emulator against Bianchi's saturation model (IEEE JSAC 18(3), 2000).
//!
//! Both models below are Bianchi's fixed point: per-station transmission probability τ(p)
//! from the backoff chain, and p = 1 − (1 − τ)^(n−1). They differ in one rule.
//!
//! - [`bianchi_2000`] is the paper's chain: every station's counter moves once per "generic
//!   slot", a busy one included.
//! - [`bianchi_legacy_dcf`] counts as the 802.11 DCF does (and the emulator, and ns-3's
//!   non-QoS `Txop`): a counter decrements only at the end of an idle slot, and is frozen
//!   for the whole busy period. The consequence, worked out by Bianchi and Tinnirello
//!   ("Remarks on IEEE 802.11 DCF performance analysis", IEEE Commun. Lett. 9(8), 2005;
//!   Bianchi, Choi, Tinnirello in *Emerging Technologies in Wireless LANs*, ch. 4, Fig. 4.8):
//!   the first slot after a busy period can only be taken by a station that was transmitting
//!   in it and drew a counter of 0; everyone else still has ≥ 1. So the model distinguishes
//!   the first boundary after a busy period (type A) from the boundaries after an idle slot
//!   (type I), where all contention happens:
//!   - a station draws b uniform in [0, W_i − 1]; b = 0 (prob 1/W_i) is a type-A attempt,
//!     uncontested after a success, and after a collision contested only by the other
//!     colliders (neglected: another collider draws 0 with probability ≈ 1/W_i as well);
//!   - b ≥ 1 is a contended attempt after exactly b type-I boundaries: τ_I = contended
//!     attempts per type-I boundary = Σ π_i (1 − 1/W_i) / Σ π_i (W_i − 1)/2, with π the
//!     stationary law of the backoff stage at each draw;
//!   - a success is followed by the winner's uncontested re-accesses (each with probability
//!     B = 1/W) and one idle slot: T_s/(1 − B) + σ of channel time carrying E[P]/(1 − B)
//!     (the refinement ns-3's `src/wifi/examples/reference/Bianchi11g.m` applies); a
//!     collision by T_c + σ, plus the colliders' dead-slot successes (probability δ);
//!   - the collision probability the emulator measures is per attempt, type-A attempts
//!     included.
//!
//! The emulator is tested against the second (the rule it implements) within 3 %; the first
//! is printed alongside. Both use the emulator's own T_s, T_c, σ and E[P].

use stc_core::medium::{saturate, DcfConfig, SaturationResult};

const W: f64 = 16.0; // CWmin + 1
const M: usize = 6; // doublings: 16 · 2⁶ = 1024 = CWmax + 1

fn w_i(i: usize) -> f64 {
    W * 2f64.powi(i.min(M) as i32)
}

/// The root in (0, 1) of the increasing function `f` (bisection).
fn root(f: impl Fn(f64) -> f64) -> f64 {
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if f(mid) < 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Bianchi 2000: (throughput fraction S, collision probability p).
fn bianchi_2000(n: u32, r: &SaturationResult) -> (f64, f64) {
    let tau = |p: f64| {
        let series: f64 = (0..M as i32).map(|i| (2.0 * p).powi(i)).sum();
        2.0 / (1.0 + W + p * W * series)
    };
    let p = root(|p| p - (1.0 - (1.0 - tau(p)).powi(n as i32 - 1)));
    let t = tau(p);
    let p_tr = 1.0 - (1.0 - t).powi(n as i32);
    let p_s = n as f64 * t * (1.0 - t).powi(n as i32 - 1) / p_tr;
    let s = p_s * p_tr * r.payload_s
        / ((1.0 - p_tr) * r.slot_s + p_tr * p_s * r.t_success_s + p_tr * (1.0 - p_s) * r.t_collision_s);
    (s, p)
}

/// Bianchi's fixed point under the legacy DCF's counting rule (module docs):
/// (throughput fraction S, collision probability per attempt).
fn bianchi_legacy_dcf(n: u32, r: &SaturationResult) -> (f64, f64) {
    // Stationary law of the backoff stage at each draw, given p for a contended attempt:
    // from stage i, a contended attempt (prob 1 − 1/W_i) collides with prob p → stage i+1
    // (capped at M); anything else → stage 0.
    let stages = |p: f64| {
        let a: Vec<f64> = (0..=M).map(|i| (1.0 - 1.0 / w_i(i)) * p).collect();
        let mut pi = vec![1.0];
        for i in 1..M {
            pi.push(pi[i - 1] * a[i - 1]);
        }
        pi.push(pi[M - 1] * a[M - 1] / (1.0 - a[M]));
        let sum: f64 = pi.iter().sum();
        pi.into_iter().map(|x| x / sum).collect::<Vec<_>>()
    };
    let tau_i = |p: f64| {
        let pi = stages(p);
        let attempts: f64 = (0..=M).map(|i| pi[i] * (1.0 - 1.0 / w_i(i))).sum();
        let boundaries: f64 = (0..=M).map(|i| pi[i] * (w_i(i) - 1.0) / 2.0).sum();
        attempts / boundaries
    };
    let p = root(|p| p - (1.0 - (1.0 - tau_i(p)).powi(n as i32 - 1)));
    let (t, pi) = (tau_i(p), stages(p));
    let n_f = n as f64;
    let p_idle = (1.0 - t).powi(n as i32);
    let p_succ = n_f * t * (1.0 - t).powi(n as i32 - 1);
    let p_coll = 1.0 - p_idle - p_succ;
    let b = 1.0 / W;
    // A collision's dead slot: each collider (E[k] of them) transmits alone in it with
    // probability 1/W of its next stage.
    let collided: Vec<f64> = (0..=M).map(|i| pi[i] * (1.0 - 1.0 / w_i(i)) * p).collect();
    let inv_w_next = (0..=M).map(|i| collided[i] / w_i(i + 1)).sum::<f64>() / collided.iter().sum::<f64>();
    let colliders = (n_f * t - p_succ) / p_coll;
    let delta = colliders * inv_w_next;
    let (sigma, t_s, t_c) = (r.slot_s, r.t_success_s, r.t_collision_s);
    let payload = (p_succ + p_coll * delta) / (1.0 - b) * r.payload_s;
    let time = p_idle * sigma
        + p_succ * (t_s / (1.0 - b) + sigma)
        + p_coll * (t_c + sigma + delta * t_s / (1.0 - b));
    let p_attempt = (0..=M).map(|i| pi[i] * (1.0 - 1.0 / w_i(i)) * p).sum::<f64>();
    (payload / time, p_attempt)
}

#[test]
fn saturation_matches_bianchis_model_under_the_dcf_counting_rule() {
    let cfg = DcfConfig {
        retry_limit: None,
        ..Default::default()
    };
    let mut failures = Vec::new();
    for payload in [1500u32, 56] {
        for n in [5u32, 10, 20, 50] {
            let r = saturate(&cfg, n, payload, 60.0, 11).unwrap();
            assert_eq!(r.drops, 0, "no drops without a retry limit");
            let (s_dcf, p_dcf) = bianchi_legacy_dcf(n, &r);
            let (s_2000, p_2000) = bianchi_2000(n, &r);
            let err = |emu: f64, model: f64| emu / model - 1.0;
            let (es, ep) = (
                err(r.throughput_fraction, s_dcf),
                err(r.collision_probability, p_dcf),
            );
            eprintln!(
                "B={payload:>4} N={n:>2} | S emu {:.4} dcf-model {s_dcf:.4} ({:+.2} %) 2000-model {s_2000:.4} ({:+.2} %) \
                 | p emu {:.4} dcf-model {p_dcf:.4} ({:+.2} %) 2000-model {p_2000:.4} ({:+.2} %)",
                r.throughput_fraction,
                100.0 * es,
                100.0 * err(r.throughput_fraction, s_2000),
                r.collision_probability,
                100.0 * ep,
                100.0 * err(r.collision_probability, p_2000),
            );
            if es.abs() > 0.03 || ep.abs() > 0.03 {
                failures.push(format!(
                    "B={payload} N={n}: S {:+.2} %, p {:+.2} %",
                    100.0 * es,
                    100.0 * ep
                ));
            }
        }
    }
    assert!(failures.is_empty(), "beyond 3 %: {failures:?}");
}

#[test]
fn saturation_reports_the_durations_it_uses() {
    let r = saturate(&DcfConfig::default(), 3, 1500, 1.0, 1).unwrap();
    // 1500 B → 262 µs PPDU; ACK 34 µs; ACK timeout 39 µs; SIFS 10, DIFS 28.
    assert_eq!(r.slot_s, 9e-6);
    assert_eq!(r.t_success_s, 334e-6);
    assert_eq!(r.t_collision_s, 329e-6);
    assert_eq!(r.payload_s, 8.0 * 1500.0 / 54e6);
    assert!(r.throughput_fraction > 0.0 && r.throughput_fraction < 1.0);
    assert!(r.utilisation > r.throughput_fraction && r.utilisation <= 1.0);
}

#[test]
fn one_backlogged_station_never_collides_and_waits_cw_min_over_two_slots() {
    // Alone, every frame after the first waits DIFS + U{0..15} slots: the throughput is
    // E[P] / (T_s + 7.5 σ) up to the sampling error of the mean backoff.
    let r = saturate(&DcfConfig::default(), 1, 1500, 20.0, 3).unwrap();
    assert_eq!((r.collisions, r.drops), (0, 0));
    let expect = r.payload_s / (r.t_success_s + 7.5 * r.slot_s);
    assert!(
        (r.throughput_fraction / expect - 1.0).abs() < 0.002,
        "{} vs {expect}",
        r.throughput_fraction
    );
}
