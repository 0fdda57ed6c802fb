//! Names for what a servo reports: Hardware Error Status bits and status-packet error numbers.

/// Hardware Error Status bits of X-series servos, with names and what to do.
pub const HARDWARE_ERROR_BITS: [(u8, &str, &str); 5] = [
    (
        0x01,
        "input voltage",
        "check the supply is within the servo's voltage limits",
    ),
    (
        0x04,
        "overheating",
        "let the servo cool, reduce load or duty",
    ),
    (
        0x08,
        "motor encoder",
        "the encoder failed: the servo may need service",
    ),
    (
        0x10,
        "electrical shock",
        "check wiring and supply for shorts",
    ),
    (
        0x20,
        "overload",
        "the load exceeded the servo's torque: remove the obstruction",
    ),
];

/// Names of the set Hardware Error Status bits, lowest bit first; unknown bits as hex.
pub fn hardware_error_names(bits: u8) -> Vec<String> {
    let mut names: Vec<String> = HARDWARE_ERROR_BITS
        .iter()
        .filter(|(b, _, _)| bits & b != 0)
        .map(|(b, n, _)| format!("{n} (0x{b:02X})"))
        .collect();
    let known = HARDWARE_ERROR_BITS
        .iter()
        .fold(0u8, |acc, (b, _, _)| acc | b);
    if bits & !known != 0 {
        names.push(format!("unknown bits 0x{:02X}", bits & !known));
    }
    names
}

/// One line describing Hardware Error Status `bits`, e.g. `overload (0x20), overheating (0x04)`.
pub fn describe_hardware_error(bits: u8) -> String {
    if bits == 0 {
        return "none".into();
    }
    hardware_error_names(bits).join(", ")
}

/// Name of a status-packet error number (the low 7 bits of the error byte).
pub fn status_error_name(code: u8) -> &'static str {
    match code & 0x7F {
        0 => "none",
        1 => "result fail",
        2 => "instruction error",
        3 => "CRC error",
        4 => "data range error",
        5 => "data length error",
        6 => "data limit error",
        7 => "access error",
        _ => "unknown error",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decodes_bits() {
        assert_eq!(
            describe_hardware_error(0x24),
            "overheating (0x04), overload (0x20)"
        );
        assert_eq!(describe_hardware_error(0x01), "input voltage (0x01)");
        assert_eq!(describe_hardware_error(0x42), "unknown bits 0x42");
        assert_eq!(describe_hardware_error(0), "none");
    }

    #[test]
    fn every_status_error_code_has_its_own_name() {
        let names: Vec<&str> = (1..=7).map(status_error_name).collect();
        assert_eq!(
            names,
            [
                "result fail",
                "instruction error",
                "CRC error",
                "data range error",
                "data length error",
                "data limit error",
                "access error"
            ]
        );
        // The alert bit (0x80) does not change the error number's name.
        assert_eq!(status_error_name(0x82), "instruction error");
        assert_eq!(status_error_name(9), "unknown error");
    }

    #[test]
    fn names_status_errors() {
        assert_eq!(status_error_name(6), "data limit error");
        assert_eq!(status_error_name(0x87), "access error");
    }
}
