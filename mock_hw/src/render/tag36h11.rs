//! The AprilTag 36h11 family, as data: the first ten code words and the bit layout.
//!
//! The code words and bit positions are those of the AprilTag 3 family definition
//! (`tag36h11.c`, University of Michigan APRIL lab): bit `i` (most significant first) of the
//! 36-bit code is the data cell at column `BIT_X[i]`, row `BIT_Y[i]` counted from the outer
//! corner of the black border (8 cells wide). A set bit is a white cell.
//!
//! The full printed tag is 10 × 10 cells: a white outer border (1 cell), a black border
//! (1 cell), and the 6 × 6 data cells. Tag coordinates used here: `(s, t)` in cells, `s` to the
//! right (columns) and `t` down (rows), with `(0, 0)` at the top-left corner of the white border
//! and `(5, 5)` the tag centre, as the tag appears when printed and viewed from the front.

use crate::error::MockError;

/// Code words of tag36h11 ids 0–9 (36 bits each).
pub const TAG36H11_CODES: [u64; 10] = [
    0x0000_000d_7e00_984b,
    0x0000_000d_da66_4ca7,
    0x0000_000d_c4a1_c821,
    0x0000_000e_17b4_70e9,
    0x0000_000e_f91d_01b1,
    0x0000_000f_429c_dd73,
    0x0000_0000_5da2_9225,
    0x0000_0001_106c_ba43,
    0x0000_0002_23be_d79d,
    0x0000_0002_1f51_213c,
];

/// Column of data bit `i` (MSB first), counted from the outer edge of the black border.
pub const BIT_X: [u8; 36] = [
    1, 2, 3, 4, 5, 2, 3, 4, 3, 6, 6, 6, 6, 6, 5, 5, 5, 4, 6, 5, 4, 3, 2, 5, 4, 3, 4, 1, 1, 1, 1, 1,
    2, 2, 2, 3,
];

/// Row of data bit `i` (MSB first), counted from the outer edge of the black border.
pub const BIT_Y: [u8; 36] = [
    1, 1, 1, 1, 1, 2, 2, 2, 3, 1, 2, 3, 4, 5, 2, 3, 4, 3, 6, 6, 6, 6, 6, 5, 5, 5, 4, 6, 5, 4, 3, 2,
    5, 4, 3, 4,
];

/// Width of the printed tag in cells (white border included).
pub const TOTAL_WIDTH_CELLS: usize = 10;

/// Width of the tag between the outer edges of the black border, in cells: the square the
/// detector reports the corners of.
pub const BLACK_BORDER_WIDTH_CELLS: usize = 8;

/// The 10 × 10 cell pattern of one tag36h11 tag: `true` is white.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TagPattern {
    id: u32,
    cells: [[bool; TOTAL_WIDTH_CELLS]; TOTAL_WIDTH_CELLS],
}

impl TagPattern {
    /// The pattern of tag36h11 `id`; only ids 0–9 are embedded.
    pub fn tag36h11(id: u32) -> Result<Self, MockError> {
        let code = *TAG36H11_CODES
            .get(id as usize)
            .ok_or(MockError::UnknownTag {
                id,
                available: TAG36H11_CODES.len() as u32,
            })?;
        // Start all black, whiten the outer ring, then set the data cells.
        let mut cells = [[false; TOTAL_WIDTH_CELLS]; TOTAL_WIDTH_CELLS];
        for (row, line) in cells.iter_mut().enumerate() {
            for (col, cell) in line.iter_mut().enumerate() {
                *cell = row == 0
                    || col == 0
                    || row == TOTAL_WIDTH_CELLS - 1
                    || col == TOTAL_WIDTH_CELLS - 1;
            }
        }
        let offset = (TOTAL_WIDTH_CELLS - BLACK_BORDER_WIDTH_CELLS) / 2;
        for i in 0..36 {
            if code & (1u64 << (35 - i)) != 0 {
                let row = BIT_Y[i] as usize + offset;
                let col = BIT_X[i] as usize + offset;
                cells[row][col] = true;
            }
        }
        Ok(Self { id, cells })
    }

    /// The tag id.
    pub fn id(&self) -> u32 {
        self.id
    }

    /// Whether cell (`row`, `col`) of the 10 × 10 pattern is white; `None` outside.
    pub fn cell(&self, row: usize, col: usize) -> Option<bool> {
        self.cells.get(row).and_then(|r| r.get(col)).copied()
    }

    /// Reflectance (0 black … 1 white) at tag coordinates `(s, t)` in cells (see the module
    /// doc); `None` outside the printed tag.
    pub fn reflectance_at(&self, s: f64, t: f64) -> Option<f64> {
        if !(0.0..TOTAL_WIDTH_CELLS as f64).contains(&s)
            || !(0.0..TOTAL_WIDTH_CELLS as f64).contains(&t)
        {
            return None;
        }
        let white = self.cell(t as usize, s as usize)?;
        Some(if white { 1.0 } else { 0.0 })
    }

    /// Read the 36-bit code back from the cells (for checking the rasteriser).
    pub fn decode(&self) -> u64 {
        let offset = (TOTAL_WIDTH_CELLS - BLACK_BORDER_WIDTH_CELLS) / 2;
        let mut code = 0u64;
        for i in 0..36 {
            code <<= 1;
            if self.cells[BIT_Y[i] as usize + offset][BIT_X[i] as usize + offset] {
                code |= 1;
            }
        }
        code
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patterns_round_trip_and_have_borders() {
        for id in 0..10 {
            let p = TagPattern::tag36h11(id).unwrap();
            assert_eq!(p.decode(), TAG36H11_CODES[id as usize]);
            for k in 0..TOTAL_WIDTH_CELLS {
                assert_eq!(p.cell(0, k), Some(true));
                assert_eq!(p.cell(9, k), Some(true));
                assert_eq!(p.cell(k, 0), Some(true));
                assert_eq!(p.cell(k, 9), Some(true));
            }
            for k in 1..9 {
                assert_eq!(p.cell(1, k), Some(false));
                assert_eq!(p.cell(8, k), Some(false));
                assert_eq!(p.cell(k, 1), Some(false));
                assert_eq!(p.cell(k, 8), Some(false));
            }
        }
    }

    #[test]
    fn bit_layout_covers_the_data_square_once() {
        let mut seen = [[false; 6]; 6];
        for i in 0..36 {
            let (x, y) = (BIT_X[i] as usize - 1, BIT_Y[i] as usize - 1);
            assert!(!seen[y][x], "bit {i} repeats a cell");
            seen[y][x] = true;
        }
    }

    #[test]
    fn unknown_id_is_refused() {
        assert!(matches!(
            TagPattern::tag36h11(10),
            Err(MockError::UnknownTag { id: 10, .. })
        ));
    }

    #[test]
    fn reflectance_outside_is_none() {
        let p = TagPattern::tag36h11(0).unwrap();
        assert_eq!(p.reflectance_at(-0.1, 5.0), None);
        assert_eq!(p.reflectance_at(5.0, 10.0), None);
        assert_eq!(p.reflectance_at(0.5, 0.5), Some(1.0));
        assert_eq!(p.reflectance_at(1.5, 1.5), Some(0.0));
    }
}
