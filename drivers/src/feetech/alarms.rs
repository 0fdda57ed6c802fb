//! The alarm bits of a Feetech status packet's error byte (and of the Status register, 65).
//! Feetech servos have no refusal codes: the byte carries only these conditions.

/// Alarm bits, with names and what to do.
pub const ALARM_BITS: [(u8, &str, &str); 5] = [
    (
        0x01,
        "input voltage",
        "check the supply (the STS3215 runs on 6-7.4 V or 12 V by version)",
    ),
    (
        0x02,
        "angle sensor",
        "the magnetic encoder failed or the goal is outside the angle limits",
    ),
    (0x04, "overheat", "let the servo cool, reduce load or duty"),
    (
        0x08,
        "over-current",
        "the motor draws too much current: check for a short or a blocked joint",
    ),
    (
        0x20,
        "overload",
        "the load exceeded the torque limit: remove the obstruction",
    ),
];

/// Names of the set alarm bits, lowest bit first; unknown bits as hex.
pub fn alarm_names(bits: u8) -> Vec<String> {
    let mut names: Vec<String> = ALARM_BITS
        .iter()
        .filter(|(b, _, _)| bits & b != 0)
        .map(|(b, n, _)| format!("{n} (0x{b:02X})"))
        .collect();
    let known = ALARM_BITS.iter().fold(0u8, |acc, (b, _, _)| acc | b);
    if bits & !known != 0 {
        names.push(format!("unknown bits 0x{:02X}", bits & !known));
    }
    names
}

/// One line describing `bits`, e.g. `overheat (0x04), overload (0x20)`.
pub fn describe_alarm(bits: u8) -> String {
    if bits == 0 {
        return "none".into();
    }
    alarm_names(bits).join(", ")
}

/// What to do about the set bits, one hint per known bit.
pub fn alarm_hints(bits: u8) -> String {
    ALARM_BITS
        .iter()
        .filter(|(b, _, _)| bits & b != 0)
        .map(|(_, _, h)| *h)
        .collect::<Vec<_>>()
        .join("; ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_bit_has_its_own_name() {
        let names: Vec<String> = [0x01, 0x02, 0x04, 0x08, 0x20]
            .iter()
            .map(|&b| describe_alarm(b))
            .collect();
        assert_eq!(
            names,
            [
                "input voltage (0x01)",
                "angle sensor (0x02)",
                "overheat (0x04)",
                "over-current (0x08)",
                "overload (0x20)"
            ]
        );
        assert_eq!(describe_alarm(0x24), "overheat (0x04), overload (0x20)");
        assert_eq!(describe_alarm(0x50), "unknown bits 0x50");
        assert_eq!(describe_alarm(0), "none");
        assert!(alarm_hints(0x20).contains("obstruction"));
    }
}
