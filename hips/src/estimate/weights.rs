//! Weight policies for On-Line HIPS (eq. 2): how the transition samples W_j are weighted
//! against the preplan samples W_i.

use serde::{Deserialize, Serialize};

use crate::error::{HipsError, Result};

/// How the m transition samples are weighted (j = 1 … m, j = m the newest).
/// Weights are dimensionless multipliers of each sample's own weight.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum TransitionWeights {
    /// The paper's: W_j = scale · j, linearly increasing, the newest most.
    Linear {
        /// Weight of the first transition sample (the paper: 1).
        scale: f64,
    },
    /// W_j = w for every transition sample.
    Constant {
        /// The weight.
        weight: f64,
    },
    /// W_j = growth^(j−1): each new sample counts `growth` times the one before.
    Exponential {
        /// Ratio between consecutive weights (> 0; > 1 favours the newest).
        growth: f64,
    },
    /// Only the newest k samples count, each with `weight`; older ones get 0.
    LastK {
        /// How many of the newest samples are used.
        k: usize,
        /// Their weight.
        weight: f64,
    },
}

/// The weights of eq. 2: preplan samples W_i and transition samples W_j.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WeightPolicy {
    /// Weight of every preplan sample (the paper: 1).
    pub preplan: f64,
    /// Weights of the transition samples.
    pub transition: TransitionWeights,
}

impl Default for WeightPolicy {
    /// The paper's policy: preplan W = 1, transition W_j = j.
    fn default() -> Self {
        Self::paper()
    }
}

fn check_weight(what: &str, w: f64) -> Result<()> {
    if !w.is_finite() {
        return Err(HipsError::NotFinite {
            what: what.to_string(),
            value: w,
        });
    }
    if w < 0.0 {
        return Err(HipsError::InvalidSetting {
            what: what.to_string(),
            reason: format!("{w} is negative"),
        });
    }
    Ok(())
}

impl WeightPolicy {
    /// The paper's policy (§2.3, §4): preplan W = 1, transition W_j = j.
    pub fn paper() -> Self {
        Self {
            preplan: 1.0,
            transition: TransitionWeights::Linear { scale: 1.0 },
        }
    }

    /// Every sample weighted 1 (eq. 2 without emphasis: a plain refit on all data).
    pub fn uniform() -> Self {
        Self {
            preplan: 1.0,
            transition: TransitionWeights::Constant { weight: 1.0 },
        }
    }

    /// Refuse NaN, negative weights and a non-positive growth.
    pub fn validate(&self) -> Result<()> {
        check_weight("weight policy preplan weight", self.preplan)?;
        match self.transition {
            TransitionWeights::Linear { scale } => check_weight("linear weight scale", scale),
            TransitionWeights::Constant { weight } => check_weight("constant weight", weight),
            TransitionWeights::LastK { weight, .. } => check_weight("last-k weight", weight),
            TransitionWeights::Exponential { growth } => {
                check_weight("exponential weight growth", growth)?;
                if growth == 0.0 {
                    return Err(HipsError::InvalidSetting {
                        what: "exponential weight growth".into(),
                        reason: "must be > 0".into(),
                    });
                }
                Ok(())
            }
        }
    }

    /// The weight W_j of transition sample `j` (1-based, j = m the newest) of `m`.
    pub fn transition_weight(&self, j: usize, m: usize) -> f64 {
        match self.transition {
            TransitionWeights::Linear { scale } => scale * j as f64,
            TransitionWeights::Constant { weight } => weight,
            TransitionWeights::Exponential { growth } => growth.powi(j as i32 - 1),
            TransitionWeights::LastK { k, weight } => {
                if j + k > m {
                    weight
                } else {
                    0.0
                }
            }
        }
    }

    /// All m transition weights, oldest first.
    pub fn transition_weights(&self, m: usize) -> Vec<f64> {
        (1..=m).map(|j| self.transition_weight(j, m)).collect()
    }
}

impl std::fmt::Display for TransitionWeights {
    /// The form [`TransitionWeights::from_str`](std::str::FromStr) reads: `linear:S`,
    /// `const:W`, `exp:G`, `last:K:W`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TransitionWeights::Linear { scale } => write!(f, "linear:{scale}"),
            TransitionWeights::Constant { weight } => write!(f, "const:{weight}"),
            TransitionWeights::Exponential { growth } => write!(f, "exp:{growth}"),
            TransitionWeights::LastK { k, weight } => write!(f, "last:{k}:{weight}"),
        }
    }
}

impl std::str::FromStr for TransitionWeights {
    type Err = HipsError;

    /// `linear:S` (W_j = S·j, the paper's is `linear:1`), `const:W`, `exp:G` (W_j = G^(j−1)),
    /// `last:K:W` (the newest K samples weighted W). Values are checked as in
    /// [`WeightPolicy::validate`].
    fn from_str(text: &str) -> Result<Self> {
        let bad = |reason: String| HipsError::InvalidSetting {
            what: format!("transition weights `{text}`"),
            reason,
        };
        let num = |v: &str| -> Result<f64> {
            v.trim()
                .parse::<f64>()
                .map_err(|e| bad(format!("`{v}` is not a number: {e}")))
        };
        let parts: Vec<&str> = text.trim().split(':').collect();
        let w = match parts.as_slice() {
            ["linear", s] => TransitionWeights::Linear { scale: num(s)? },
            ["const", w] => TransitionWeights::Constant { weight: num(w)? },
            ["exp", g] => TransitionWeights::Exponential { growth: num(g)? },
            ["last", k, w] => TransitionWeights::LastK {
                k: k.trim()
                    .parse()
                    .map_err(|e| bad(format!("`{k}` is not a count: {e}")))?,
                weight: num(w)?,
            },
            _ => {
                return Err(bad(
                    "expected linear:S, const:W, exp:G or last:K:W".to_string()
                ))
            }
        };
        WeightPolicy {
            preplan: 1.0,
            transition: w,
        }
        .validate()
        .map_err(|e| bad(e.to_string()))?;
        Ok(w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transition_weights_parse_and_print_the_same() {
        for text in ["linear:1", "const:10", "exp:1.5", "last:5:2"] {
            let w: TransitionWeights = text.parse().unwrap();
            assert_eq!(w.to_string(), text);
        }
        let w: TransitionWeights = "linear:2".parse().unwrap();
        assert_eq!(w, TransitionWeights::Linear { scale: 2.0 });
        for bad in [
            "", "linear", "linear:x", "exp:0", "const:-1", "last:2", "cubic:3",
        ] {
            let e = bad.parse::<TransitionWeights>().unwrap_err();
            assert!(e.to_string().contains(bad), "{bad}: {e}");
        }
    }

    #[test]
    fn paper_policy_is_linear_newest_most() {
        let w = WeightPolicy::paper().transition_weights(4);
        assert_eq!(w, vec![1.0, 2.0, 3.0, 4.0]);
        assert_eq!(WeightPolicy::paper().preplan, 1.0);
    }

    #[test]
    fn other_policies() {
        let p = WeightPolicy {
            preplan: 1.0,
            transition: TransitionWeights::LastK { k: 2, weight: 5.0 },
        };
        assert_eq!(p.transition_weights(4), vec![0.0, 0.0, 5.0, 5.0]);
        assert_eq!(p.transition_weights(1), vec![5.0]);
        let p = WeightPolicy {
            preplan: 1.0,
            transition: TransitionWeights::Exponential { growth: 2.0 },
        };
        assert_eq!(p.transition_weights(3), vec![1.0, 2.0, 4.0]);
        assert_eq!(
            WeightPolicy::uniform().transition_weights(2),
            vec![1.0, 1.0]
        );
    }

    #[test]
    fn bad_policies_are_refused() {
        let mut p = WeightPolicy::paper();
        p.preplan = f64::NAN;
        assert!(p.validate().is_err());
        let p = WeightPolicy {
            preplan: 1.0,
            transition: TransitionWeights::Exponential { growth: 0.0 },
        };
        assert!(p.validate().is_err());
        assert!(WeightPolicy::paper().validate().is_ok());
    }
}
