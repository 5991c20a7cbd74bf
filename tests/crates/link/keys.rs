//! The key expressions `stc/<run>/…`.

use stc_link::Keys;

#[test]
fn keys_are_namespaced_and_valid_zenoh_key_expressions() {
    let k = Keys::new("run-7.a_b").unwrap();
    let all = [
        k.hello(),
        k.welcome(),
        k.control(),
        k.uplink(3),
        k.downlink(3),
        k.ground_truth(3),
        k.status(3),
        k.receipt(3),
        k.clock_from_centre(3),
        k.clock_from_robot(3),
        k.alive_centre(),
        k.alive_robot(3),
    ];
    assert_eq!(k.uplink(3), "stc/run-7.a_b/robot3/uplink");
    assert_eq!(k.clock_from_robot(0), "stc/run-7.a_b/robot0/clock/from_robot");
    for key in &all {
        assert!(
            stc_link::zenoh::key_expr::KeyExpr::try_from(key.as_str()).is_ok(),
            "{key}"
        );
        assert!(key.starts_with("stc/run-7.a_b/"));
    }
    let unique: std::collections::BTreeSet<_> = all.iter().collect();
    assert_eq!(unique.len(), all.len());
    let other = Keys::new("run-8").unwrap();
    assert_ne!(other.uplink(3), k.uplink(3));
}

#[test]
fn run_ids_with_key_expression_syntax_are_refused() {
    for bad in ["", "a/b", "a*", "$*", "a?b", "a#b", "**"] {
        assert!(Keys::new(bad).is_err(), "{bad:?}");
    }
}
