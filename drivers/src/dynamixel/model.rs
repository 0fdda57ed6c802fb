//! The X-series servo models the driver knows, by Model Number register value.

use std::fmt;

/// An X-series model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Model {
    /// XL330-M288-T (5 V).
    Xl330M288,
    /// XL430-W250-T.
    Xl430W250,
    /// XM430-W350-T/R.
    Xm430W350,
    /// XM540-W270-T/R.
    Xm540W270,
    /// XH430-W350-T/R.
    Xh430W350,
}

impl Model {
    /// All known models.
    pub const ALL: [Model; 5] = [
        Self::Xl330M288,
        Self::Xl430W250,
        Self::Xm430W350,
        Self::Xm540W270,
        Self::Xh430W350,
    ];

    /// The Model Number register value (address 0).
    pub fn number(self) -> u16 {
        match self {
            Self::Xl330M288 => 1200,
            Self::Xl430W250 => 1060,
            Self::Xm430W350 => 1020,
            Self::Xm540W270 => 1120,
            Self::Xh430W350 => 1010,
        }
    }

    /// The model with this Model Number, if known.
    pub fn from_number(number: u16) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.number() == number)
    }

    /// Lower-case name, e.g. `xm430-w350`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Xl330M288 => "xl330-m288",
            Self::Xl430W250 => "xl430-w250",
            Self::Xm430W350 => "xm430-w350",
            Self::Xm540W270 => "xm540-w270",
            Self::Xh430W350 => "xh430-w350",
        }
    }

    /// Parse a name, case-insensitive, with or without the `-t`/`-r` suffix.
    pub fn from_name(name: &str) -> Option<Self> {
        let n = name.trim().to_ascii_lowercase();
        let n = n.trim_end_matches("-t").trim_end_matches("-r");
        Self::ALL.into_iter().find(|m| m.name() == n)
    }

    /// Unit of Present Current / Current Limit (mA), or `None` for a model that reports Present
    /// Load in 0.1 % and has no Current Limit register (XL430).
    pub fn current_unit_ma(self) -> Option<f64> {
        match self {
            Self::Xl330M288 => Some(1.0),
            Self::Xl430W250 => None,
            Self::Xm430W350 | Self::Xm540W270 => Some(2.69),
            Self::Xh430W350 => Some(1.34),
        }
    }

    /// Load (% of the servo's maximum) from the Present Load/Current register (126): for XL430
    /// the register is load in 0.1 %; for current-sensing models it is current as a share of
    /// `current_limit_raw` (register 38). The sign (direction) is dropped.
    pub fn load_percent(self, raw: i16, current_limit_raw: i64) -> f64 {
        let raw = f64::from(raw).abs();
        match self.current_unit_ma() {
            None => raw * 0.1,
            Some(_) => 100.0 * raw / (current_limit_raw.max(1) as f64),
        }
    }

    /// Encoder counts per output-shaft turn (4096 for every X-series model).
    pub fn counts_per_turn(self) -> u32 {
        4096
    }
}

impl fmt::Display for Model {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A name for any Model Number, known or not (for messages).
pub fn model_name(number: u16) -> String {
    Model::from_number(number).map_or_else(
        || format!("unknown model {number}"),
        |m| m.name().to_string(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_and_names_round_trip() {
        for m in Model::ALL {
            assert_eq!(Model::from_number(m.number()), Some(m));
            assert_eq!(Model::from_name(m.name()), Some(m));
        }
        assert_eq!(Model::from_name("XM430-W350-R"), Some(Model::Xm430W350));
        assert_eq!(model_name(12), "unknown model 12");
    }
}
