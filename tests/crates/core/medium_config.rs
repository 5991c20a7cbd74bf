//! The DCF emulator's configuration: defaults, TOML and validation.

use stc_core::medium::airtime::Airtime80211g;
use stc_core::medium::*;

#[test]
fn defaults_are_the_erp_ofdm_values_and_round_trip() {
    let c = DcfConfig::default();
    c.validate().unwrap();
    assert_eq!((c.slot_ns, c.sifs_ns, c.difs_ns()), (9_000, 10_000, 28_000));
    assert_eq!((c.cw_min, c.cw_max, c.retry_limit), (15, 1023, Some(7)));
    assert_eq!(c.access_seconds(56), Airtime80211g::default().access_seconds(56));
    let mut u = c.clone();
    u.retry_limit = None;
    u.background.push(BackgroundConfig {
        rate_hz: 100.0,
        payload_bytes: 200,
    });
    let text = toml::to_string(&u).unwrap();
    assert!(text.contains("retry_limit = \"none\""), "{text}");
    assert_eq!(DcfConfig::from_toml(&text).unwrap(), u);
    assert_eq!(DcfConfig::from_toml("").unwrap(), c);
}

#[test]
fn bad_values_name_their_key() {
    let key = |text: &str| DcfConfig::from_toml(text).unwrap_err().key;
    assert_eq!(key("slot_ns = 0"), "slot_ns");
    assert_eq!(key("cw_min = 16"), "cw_min");
    assert_eq!(key("cw_min = 31\ncw_max = 15"), "cw_max");
    assert_eq!(key("retry_limit = 0"), "retry_limit");
    assert!(DcfConfig::from_toml("retry_limit = \"never\"")
        .unwrap_err()
        .message
        .contains("retry_limit"));
    assert!(DcfConfig::from_toml("retry_limit = -1").is_err());
    assert_eq!(key("data_rate_mbps = 11.0"), "data_rate_mbps");
    assert!(DcfConfig::from_toml("slot = 9")
        .unwrap_err()
        .message
        .contains("unknown field"));
    assert_eq!(
        key("[[background]]\nrate_hz = -1.0\npayload_bytes = 10"),
        "background[0].rate_hz"
    );
    assert_eq!(
        key("[[background]]\nrate_hz = 1.0\npayload_bytes = 9000"),
        "background[0].payload_bytes"
    );
    // 1500-byte frames take ≈ 0.41 ms each: 2 500 Hz asks for ≈ 103 % of the channel.
    let over = "[[background]]\nrate_hz = 2500.0\npayload_bytes = 1500";
    let e = DcfConfig::from_toml(over).unwrap_err();
    assert_eq!(e.key, "background");
    assert!(e.to_string().contains("capacity"), "{e}");
    // Split over two stations, the same load is refused too; half of it is accepted.
    let two = "[[background]]\nrate_hz = 1250.0\npayload_bytes = 1500\n\
               [[background]]\nrate_hz = 1250.0\npayload_bytes = 1500";
    assert_eq!(key(two), "background");
    DcfConfig::from_toml("[[background]]\nrate_hz = 1250.0\npayload_bytes = 1500").unwrap();
}
