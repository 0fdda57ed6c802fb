//! Byte stuffing of Dynamixel protocol 2.0.
//!
//! Inside a packet body the sequence `FF FF FD` would look like the start of a header, so the
//! sender inserts an extra `FD` after it (`FF FF FD` → `FF FF FD FD`) and the receiver removes
//! it. The length field and the CRC are computed over the stuffed bytes.

/// Stuff `raw` (instruction parameters or status parameters) for sending.
pub fn stuff(raw: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(raw.len() + raw.len() / 3 + 1);
    for &b in raw {
        out.push(b);
        let n = out.len();
        // Sequences cannot overlap (FD is not FF), so checking the last three bytes suffices.
        if n >= 3 && out[n - 3..] == [0xFF, 0xFF, 0xFD] {
            out.push(0xFD);
        }
    }
    out
}

/// Remove stuffing from received bytes: every `FF FF FD FD` becomes `FF FF FD`.
pub fn unstuff(stuffed: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(stuffed.len());
    let mut i = 0;
    while i < stuffed.len() {
        out.push(stuffed[i]);
        if stuffed[i] == 0xFD
            && i >= 2
            && stuffed[i - 2..i] == [0xFF, 0xFF]
            && stuffed.get(i + 1) == Some(&0xFD)
        {
            i += 1; // skip the inserted FD
        }
        i += 1;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn stuffs_the_header_sequence() {
        assert_eq!(stuff(&[0xFF, 0xFF, 0xFD]), vec![0xFF, 0xFF, 0xFD, 0xFD]);
        assert_eq!(
            stuff(&[1, 0xFF, 0xFF, 0xFD, 2]),
            vec![1, 0xFF, 0xFF, 0xFD, 0xFD, 2]
        );
        assert_eq!(stuff(&[0xFF, 0xFD, 0xFD]), vec![0xFF, 0xFD, 0xFD]);
        assert_eq!(
            stuff(&[0xFF, 0xFF, 0xFF, 0xFD]),
            vec![0xFF, 0xFF, 0xFF, 0xFD, 0xFD]
        );
    }

    #[test]
    fn unstuffs_the_header_sequence() {
        assert_eq!(unstuff(&[0xFF, 0xFF, 0xFD, 0xFD]), vec![0xFF, 0xFF, 0xFD]);
        assert_eq!(
            unstuff(&[0xFF, 0xFF, 0xFD, 0xFD, 0xFF, 0xFF, 0xFD, 0xFD]),
            vec![0xFF, 0xFF, 0xFD, 0xFF, 0xFF, 0xFD]
        );
    }

    fn header_rich() -> impl Strategy<Value = Vec<u8>> {
        proptest::collection::vec(
            prop_oneof![Just(0xFFu8), Just(0xFDu8), Just(0x00u8), any::<u8>()],
            0..80,
        )
    }

    proptest! {
        #[test]
        fn round_trip(raw in header_rich()) {
            let stuffed = stuff(&raw);
            prop_assert_eq!(unstuff(&stuffed), raw);
        }

        #[test]
        fn stuffed_has_no_unstuffed_header(raw in header_rich()) {
            let stuffed = stuff(&raw);
            // Every FF FF FD in the stuffed bytes is followed by the inserted FD.
            for i in 0..stuffed.len().saturating_sub(2) {
                if stuffed[i..i + 3] == [0xFF, 0xFF, 0xFD] {
                    prop_assert_eq!(stuffed.get(i + 3), Some(&0xFD));
                }
            }
        }
    }
}
