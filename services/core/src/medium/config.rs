//! The configuration of the DCF emulator (`[medium]` in TOML) and its validation.

use super::airtime::{self, Airtime80211g, MAX_PAYLOAD_BYTES};
use crate::time::Nanos;
use serde::{Deserialize, Serialize};

/// A configuration value the emulator refuses, with the key that holds it.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("medium: `{key}` {message}")]
pub struct DcfConfigError {
    /// The offending key (`background[1].rate_hz`, `retry_limit`, …).
    pub key: String,
    /// What is wrong with it.
    pub message: String,
}

impl DcfConfigError {
    pub(crate) fn new(key: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            key: key.into(),
            message: message.into(),
        }
    }
}

/// One background station: Poisson frame arrivals standing for the paper's "other control
/// tasks" sharing the channel.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BackgroundConfig {
    /// Mean frame arrival rate (frames per second).
    pub rate_hz: f64,
    /// Message bytes per frame (framed like every frame: UDP/IPv4/LLC-SNAP/MAC).
    pub payload_bytes: u32,
}

/// The IEEE 802.11g DCF emulator's parameters. The defaults are the ERP-OFDM values.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DcfConfig {
    /// Slot time σ (ns).
    pub slot_ns: Nanos,
    /// SIFS (ns). DIFS is SIFS + 2σ.
    pub sifs_ns: Nanos,
    /// CWmin (a power of two minus one).
    pub cw_min: u32,
    /// CWmax (a power of two minus one, ≥ CWmin).
    pub cw_max: u32,
    /// At most this many transmission attempts per frame (dot11ShortRetryLimit: the frame is
    /// dropped when its `retry_limit`-th attempt fails); `"none"` = retry until delivered.
    #[serde(with = "retry_limit_serde")]
    pub retry_limit: Option<u32>,
    /// Data PHY rate (Mbit/s).
    pub data_rate_mbps: f64,
    /// Control (ACK) PHY rate (Mbit/s).
    pub control_rate_mbps: f64,
    /// Background stations (ids after the caller's stations, in this order).
    pub background: Vec<BackgroundConfig>,
    /// Seed of the medium's random streams (backoff draws, background arrivals).
    pub seed: u64,
}

impl Default for DcfConfig {
    fn default() -> Self {
        let air = Airtime80211g::default();
        Self {
            slot_ns: airtime::SLOT,
            sifs_ns: airtime::SIFS,
            cw_min: airtime::CW_MIN,
            cw_max: airtime::CW_MAX,
            retry_limit: Some(7),
            data_rate_mbps: air.data_rate_mbps,
            control_rate_mbps: air.control_rate_mbps,
            background: Vec::new(),
            seed: 0,
        }
    }
}

/// The longest slot or SIFS accepted (1 ms): far above any 802.11 PHY, and keeps sums of
/// durations far from `i64` overflow.
const MAX_TIMING_NS: Nanos = 1_000_000;
/// The largest contention window accepted (2¹⁵ − 1, the largest the standard's 15-bit
/// ECWmax exponent allows).
const MAX_CW: u32 = (1 << 15) - 1;

impl DcfConfig {
    /// The airtime model these rates give.
    pub fn airtime(&self) -> Airtime80211g {
        Airtime80211g {
            data_rate_mbps: self.data_rate_mbps,
            control_rate_mbps: self.control_rate_mbps,
        }
    }

    /// DIFS = SIFS + 2σ.
    pub fn difs_ns(&self) -> Nanos {
        self.sifs_ns + 2 * self.slot_ns
    }

    /// The ACK timeout: SIFS + σ + the ACK's preamble and SIGNAL.
    pub fn ack_timeout_ns(&self) -> Nanos {
        self.sifs_ns + self.slot_ns + airtime::PREAMBLE_AND_SIGNAL
    }

    /// Mean channel time of one uncontended access carrying `payload_bytes` with these
    /// timings: DIFS + CWmin/2 slots + data PPDU + SIFS + ACK (s). With the default timings
    /// this is [`Airtime80211g::access_seconds`].
    pub fn access_seconds(&self, payload_bytes: usize) -> f64 {
        let air = self.airtime();
        let us = |ns: Nanos| ns as f64 / 1_000.0;
        // The same sum, in the same order, as the airtime model's.
        (us(self.difs_ns())
            + self.cw_min as f64 / 2.0 * us(self.slot_ns)
            + us(air.data_ppdu(payload_bytes))
            + us(self.sifs_ns)
            + us(air.ack_ppdu()))
            * 1e-6
    }

    /// The share of the channel's time the background stations ask for: Σ rate × access time.
    pub fn background_load(&self) -> f64 {
        self.background
            .iter()
            .map(|b| b.rate_hz * self.access_seconds(b.payload_bytes as usize))
            .sum()
    }

    /// Refuses values the emulator cannot run with, naming the key.
    pub fn validate(&self) -> Result<(), DcfConfigError> {
        for (key, v) in [("slot_ns", self.slot_ns), ("sifs_ns", self.sifs_ns)] {
            if v <= 0 || v > MAX_TIMING_NS {
                return Err(DcfConfigError::new(
                    key,
                    format!("must be in 1..={MAX_TIMING_NS} ns, got {v}"),
                ));
            }
        }
        for (key, v) in [("cw_min", self.cw_min), ("cw_max", self.cw_max)] {
            if v == 0 || v > MAX_CW || !(v + 1).is_power_of_two() {
                return Err(DcfConfigError::new(
                    key,
                    format!("must be a power of two minus one in 1..={MAX_CW}, got {v}"),
                ));
            }
        }
        if self.cw_max < self.cw_min {
            return Err(DcfConfigError::new(
                "cw_max",
                format!("must be ≥ cw_min ({}), got {}", self.cw_min, self.cw_max),
            ));
        }
        if self.retry_limit == Some(0) {
            return Err(DcfConfigError::new(
                "retry_limit",
                "must be at least 1 attempt, or \"none\" for unlimited",
            ));
        }
        for (key, r) in [
            ("data_rate_mbps", self.data_rate_mbps),
            ("control_rate_mbps", self.control_rate_mbps),
        ] {
            if !airtime::ERP_OFDM_RATES_MBPS.contains(&r) {
                return Err(DcfConfigError::new(
                    key,
                    format!("must be an ERP-OFDM rate (6, 9, 12, 18, 24, 36, 48 or 54), got {r}"),
                ));
            }
        }
        for (i, b) in self.background.iter().enumerate() {
            if !(b.rate_hz.is_finite() && b.rate_hz > 0.0) {
                return Err(DcfConfigError::new(
                    format!("background[{i}].rate_hz"),
                    format!(
                        "must be a positive number of frames per second, got {}",
                        b.rate_hz
                    ),
                ));
            }
            if b.payload_bytes as usize > MAX_PAYLOAD_BYTES {
                return Err(DcfConfigError::new(
                    format!("background[{i}].payload_bytes"),
                    format!(
                        "must be at most {MAX_PAYLOAD_BYTES} (one MPDU), got {}",
                        b.payload_bytes
                    ),
                ));
            }
        }
        let load = self.background_load();
        if load >= 1.0 {
            return Err(DcfConfigError::new(
                "background",
                format!(
                    "asks for {:.1} % of the channel's time (Σ rate_hz × {} per access), at or above its \
                     capacity: the background queues would grow without bound",
                    100.0 * load,
                    "(DIFS + CWmin/2 slots + data + SIFS + ACK)"
                ),
            ));
        }
        Ok(())
    }

    /// Parses a `[medium]` table from TOML and validates it.
    pub fn from_toml(text: &str) -> Result<Self, DcfConfigError> {
        let cfg: DcfConfig =
            toml::from_str(text).map_err(|e| DcfConfigError::new("medium", e.message().to_string()))?;
        cfg.validate()?;
        Ok(cfg)
    }
}

/// `retry_limit = 7` or `retry_limit = "none"`.
mod retry_limit_serde {
    use serde::de::{self, Visitor};
    use serde::{Deserializer, Serializer};
    use std::fmt;

    pub fn serialize<S: Serializer>(v: &Option<u32>, s: S) -> Result<S::Ok, S::Error> {
        match v {
            Some(n) => s.serialize_u32(*n),
            None => s.serialize_str("none"),
        }
    }

    struct V;

    impl Visitor<'_> for V {
        type Value = Option<u32>;

        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            f.write_str("a number of attempts (≥ 1) or \"none\"")
        }

        fn visit_u64<E: de::Error>(self, v: u64) -> Result<Self::Value, E> {
            u32::try_from(v)
                .map(Some)
                .map_err(|_| E::custom(format!("retry_limit {v} is too large")))
        }

        fn visit_i64<E: de::Error>(self, v: i64) -> Result<Self::Value, E> {
            u64::try_from(v)
                .map_err(|_| E::custom(format!("retry_limit must not be negative, got {v}")))
                .and_then(|v| self.visit_u64(v))
        }

        fn visit_str<E: de::Error>(self, v: &str) -> Result<Self::Value, E> {
            if v == "none" {
                Ok(None)
            } else {
                Err(E::custom(format!(
                    "retry_limit must be a number or \"none\", got {v:?}"
                )))
            }
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<u32>, D::Error> {
        d.deserialize_any(V)
    }
}
