//! The traced simulator against the plain one.

use stc_core::scenario::preset;
use stc_core::traced::*;

#[test]
fn traced_report_equals_the_plain_report_and_the_trace_is_consistent() {
    for name in stc_core::PRESET_NAMES {
        for trigger in ["lyapunov", "periodic:1", "error:0.25"] {
            let spec = preset(name)
                .unwrap()
                .with_trigger(trigger)
                .unwrap()
                .compile()
                .unwrap();
            let plain = stc_core::simulate(&spec).unwrap();
            let (traced, trace) = simulate_traced(&spec).unwrap();
            assert_eq!(plain, traced, "{name} {trigger}");
            assert_eq!(plain.d_rms_m.to_bits(), traced.d_rms_m.to_bits());
            assert_eq!(trace.updates.len() as u64, plain.updates);
            let grid = (spec.trigger.horizon / spec.metric_step) as usize;
            assert_eq!(trace.samples.len(), grid, "{name} {trigger}");
            let rms = (trace.samples.iter().map(|s| s.distance * s.distance).sum::<f64>()
                / trace.samples.len() as f64)
                .sqrt();
            assert!(
                (rms - plain.d_rms_m).abs() < 1e-9 * (1.0 + rms),
                "{rms} vs {}",
                plain.d_rms_m
            );
            for (u, t) in trace.updates.iter().zip(&plain.update_times_ns) {
                assert_eq!(u.record.t, *t);
            }
        }
    }
}
