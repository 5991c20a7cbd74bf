//! IEEE 802.11g airtime of one channel access (ERP-OFDM, short slot, no RTS/CTS).
//!
//! This is the project's one model of frame durations: the monitor's utilisation figure
//! ([`Airtime80211g::access_seconds`]) and the DCF emulator ([`super::Dcf`]) both take their
//! times from here.
//!
//! One access = one unicast data frame and its ACK:
//! `DIFS + mean backoff + data PPDU + SIFS + ACK PPDU`, where
//! - slot 9 µs, SIFS 10 µs, DIFS = SIFS + 2 slots = 28 µs;
//! - mean backoff of a first attempt = CWmin/2 slots = 7.5 × 9 µs = 67.5 µs (CWmin = 15);
//! - a PPDU lasts 16 µs preamble + 4 µs SIGNAL + 4 µs per OFDM symbol + 6 µs signal
//!   extension, with `ceil((16 service + 6 tail + 8·bytes) / N_DBPS)` symbols, N_DBPS = 4 × rate;
//! - the data MPDU carries the message inside UDP/IPv4/LLC-SNAP: 24 MAC header + 8 LLC/SNAP +
//!   20 IPv4 + 8 UDP + payload + 4 FCS bytes, at the data rate (default 54 Mbit/s);
//! - the ACK is 14 bytes at the control rate (24 Mbit/s): 34 µs;
//! - the ACK timeout is SIFS + slot + the ACK's PHY preamble and SIGNAL (20 µs) = 39 µs
//!   (IEEE 802.11-2016 10.3.2.9: aSIFSTime + aSlotTime + aRxPHYStartDelay; ns-3 uses the
//!   same sum).

use crate::time::Nanos;
use serde::{Deserialize, Serialize};

/// Parameters of the airtime model.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Airtime80211g {
    /// Data PHY rate (Mbit/s), one of 6, 9, 12, 18, 24, 36, 48, 54.
    pub data_rate_mbps: f64,
    /// Control (ACK) PHY rate (Mbit/s).
    pub control_rate_mbps: f64,
}

impl Default for Airtime80211g {
    fn default() -> Self {
        Self {
            data_rate_mbps: 54.0,
            control_rate_mbps: 24.0,
        }
    }
}

/// The ERP-OFDM PHY rates (Mbit/s).
pub const ERP_OFDM_RATES_MBPS: [f64; 8] = [6.0, 9.0, 12.0, 18.0, 24.0, 36.0, 48.0, 54.0];

/// Slot time σ (ERP short slot).
pub const SLOT: Nanos = 9_000;
/// SIFS.
pub const SIFS: Nanos = 10_000;
/// DIFS = SIFS + 2 slots.
pub const DIFS: Nanos = SIFS + 2 * SLOT;
/// CWmin of ERP-OFDM.
pub const CW_MIN: u32 = 15;
/// CWmax of ERP-OFDM.
pub const CW_MAX: u32 = 1023;
/// PHY preamble plus SIGNAL field of an OFDM PPDU.
pub const PREAMBLE_AND_SIGNAL: Nanos = 16_000 + 4_000;
/// Signal extension at the end of an ERP-OFDM PPDU.
pub const SIGNAL_EXTENSION: Nanos = 6_000;
/// One OFDM symbol.
pub const SYMBOL: Nanos = 4_000;

const SLOT_US: f64 = 9.0;
const SIFS_US: f64 = 10.0;
const DIFS_US: f64 = SIFS_US + 2.0 * SLOT_US;
const CW_MIN_F: f64 = CW_MIN as f64;
/// MAC header + LLC/SNAP + IPv4 + UDP + FCS bytes around a payload.
pub const FRAME_OVERHEAD_BYTES: usize = 24 + 8 + 20 + 8 + 4;
/// The largest MPDU of a legacy (non-HT) 802.11 frame, header and FCS included.
pub const MAX_MPDU_BYTES: usize = 2346;
/// The largest payload that fits one MPDU around [`FRAME_OVERHEAD_BYTES`].
pub const MAX_PAYLOAD_BYTES: usize = MAX_MPDU_BYTES - FRAME_OVERHEAD_BYTES;
/// The bytes of an ACK frame (MPDU).
pub const ACK_BYTES: usize = 14;

/// Data bits per OFDM symbol at `rate_mbps` (4 µs symbols: N_DBPS = 4 × rate).
fn bits_per_symbol(rate_mbps: f64) -> u64 {
    // Integer for every ERP-OFDM rate (24 … 216); `validate` refuses others.
    ((4.0 * rate_mbps).round() as u64).max(1)
}

/// Duration of a PPDU carrying `bytes` of MPDU at `rate_mbps`.
pub fn ppdu(bytes: usize, rate_mbps: f64) -> Nanos {
    let bits = 16 + 6 + 8 * bytes as u64;
    let symbols = bits.div_ceil(bits_per_symbol(rate_mbps));
    PREAMBLE_AND_SIGNAL + SYMBOL * symbols as Nanos + SIGNAL_EXTENSION
}

fn ppdu_us(bytes: usize, rate_mbps: f64) -> f64 {
    // Whole microseconds for every ERP rate, so this is the same f64 the model always had.
    ppdu(bytes, rate_mbps) as f64 / 1_000.0
}

impl Airtime80211g {
    /// Airtime of one access carrying `payload_bytes` of message, in seconds.
    pub fn access_seconds(&self, payload_bytes: usize) -> f64 {
        let data = ppdu_us(payload_bytes + FRAME_OVERHEAD_BYTES, self.data_rate_mbps);
        let ack = ppdu_us(ACK_BYTES, self.control_rate_mbps);
        (DIFS_US + CW_MIN_F / 2.0 * SLOT_US + data + SIFS_US + ack) * 1e-6
    }

    /// The data PPDU carrying a message of `payload_bytes` (UDP/IPv4/LLC-SNAP/MAC framing).
    pub fn data_ppdu(&self, payload_bytes: usize) -> Nanos {
        ppdu(payload_bytes + FRAME_OVERHEAD_BYTES, self.data_rate_mbps)
    }

    /// The ACK PPDU (14 bytes at the control rate).
    pub fn ack_ppdu(&self) -> Nanos {
        ppdu(ACK_BYTES, self.control_rate_mbps)
    }

    /// How long a sender waits for the ACK after its data PPDU ends:
    /// SIFS + slot + the ACK's preamble and SIGNAL.
    pub fn ack_timeout(&self) -> Nanos {
        SIFS + SLOT + PREAMBLE_AND_SIGNAL
    }

    /// Time on the air of the payload bits alone at the data rate (s): Bianchi's E\[P\].
    pub fn payload_seconds(&self, payload_bytes: usize) -> f64 {
        8.0 * payload_bytes as f64 / (self.data_rate_mbps * 1e6)
    }

    /// Whether both rates are ERP-OFDM rates (the durations above assume so).
    pub fn rates_are_erp_ofdm(&self) -> bool {
        let ok = |r: f64| ERP_OFDM_RATES_MBPS.contains(&r);
        ok(self.data_rate_mbps) && ok(self.control_rate_mbps)
    }
}
