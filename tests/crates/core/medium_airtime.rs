//! The 802.11g airtime model.

use stc_core::medium::airtime::*;

#[test]
fn known_frame_durations() {
    // A 14-byte ACK at 24 Mbit/s: 2 symbols → 20 + 8 + 6 = 34 µs.
    assert_eq!(ppdu(14, 24.0), 34_000);
    // 56-byte payload → 120-byte MPDU at 54 Mbit/s: ceil(982/216) = 5 symbols → 46 µs.
    assert_eq!(ppdu(56 + FRAME_OVERHEAD_BYTES, 54.0), 46_000);
    let a = Airtime80211g::default().access_seconds(56);
    assert!((a - (28.0 + 67.5 + 46.0 + 10.0 + 34.0) * 1e-6).abs() < 1e-15);
    // Lower rates cost more airtime.
    let slow = Airtime80211g {
        data_rate_mbps: 6.0,
        control_rate_mbps: 6.0,
    }
    .access_seconds(56);
    assert!(slow > a);
}

#[test]
fn access_seconds_is_bit_for_bit_the_monitors_former_float_formula() {
    // The monitor's model before it moved here, verbatim.
    fn old_ppdu_us(bytes: usize, rate_mbps: f64) -> f64 {
        let bits_per_symbol = 4.0 * rate_mbps;
        let symbols = ((16.0 + 6.0 + 8.0 * bytes as f64) / bits_per_symbol).ceil();
        16.0 + 4.0 + 4.0 * symbols + 6.0
    }
    fn old_access_seconds(a: &Airtime80211g, payload_bytes: usize) -> f64 {
        // Its constants in µs (floats), from the model's integer nanoseconds.
        let (slot_us, sifs_us) = (SLOT as f64 / 1e3, SIFS as f64 / 1e3);
        let difs_us = sifs_us + 2.0 * slot_us;
        let data = old_ppdu_us(payload_bytes + FRAME_OVERHEAD_BYTES, a.data_rate_mbps);
        let ack = old_ppdu_us(ACK_BYTES, a.control_rate_mbps);
        (difs_us + f64::from(CW_MIN) / 2.0 * slot_us + data + sifs_us + ack) * 1e-6
    }
    for data_rate_mbps in ERP_OFDM_RATES_MBPS {
        for control_rate_mbps in [6.0, 12.0, 24.0] {
            let a = Airtime80211g {
                data_rate_mbps,
                control_rate_mbps,
            };
            for bytes in 0..=MAX_PAYLOAD_BYTES {
                assert_eq!(
                    a.access_seconds(bytes).to_bits(),
                    old_access_seconds(&a, bytes).to_bits(),
                    "{data_rate_mbps} {bytes}"
                );
            }
        }
    }
}

#[test]
fn integer_durations_agree_with_the_formula() {
    let air = Airtime80211g::default();
    assert_eq!(air.ack_ppdu(), 34_000);
    assert_eq!(air.data_ppdu(56), 46_000);
    // 1500-byte payload → 1564-byte MPDU: ceil(12534/216) = 59 symbols → 262 µs.
    assert_eq!(air.data_ppdu(1500), 262_000);
    assert_eq!(air.ack_timeout(), 39_000);
    assert_eq!(DIFS, 28_000);
    // Every ERP rate has a whole number of data bits per symbol.
    for r in ERP_OFDM_RATES_MBPS {
        assert_eq!((4.0 * r).fract(), 0.0);
        let d = ppdu(100, r);
        assert_eq!((d - PREAMBLE_AND_SIGNAL - SIGNAL_EXTENSION) % SYMBOL, 0);
    }
    assert!(air.rates_are_erp_ofdm());
    assert!(!Airtime80211g {
        data_rate_mbps: 11.0,
        control_rate_mbps: 24.0
    }
    .rates_are_erp_ofdm());
}
