//! Fault injection for the simulated arm: a plan of what goes wrong on which move.

use std::collections::BTreeMap;

/// One injected fault.
#[derive(Debug, Clone, PartialEq)]
pub enum Fault {
    /// The move is refused with an error; nothing moves.
    FailMove,
    /// Joint `joint` stalls after covering `fraction` (0…1) of its way; the other joints
    /// arrive. The move then times out.
    Stall {
        /// Stalling joint (0-based).
        joint: usize,
        /// Fraction of the way covered before the stall.
        fraction: f64,
    },
    /// The arm arrives, then the driver reports this error (an overload flag, say).
    ReportError(String),
    /// Reading the joints after this move fails once.
    ReadError,
}

/// Which faults happen on which move (0-based move index on the arm).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FaultPlan {
    faults: BTreeMap<usize, Fault>,
}

impl FaultPlan {
    /// No faults.
    pub fn none() -> Self {
        Self::default()
    }

    /// Add `fault` on move `move_index` (replacing a fault already planned there).
    pub fn on_move(mut self, move_index: usize, fault: Fault) -> Self {
        self.faults.insert(move_index, fault);
        self
    }

    /// The fault planned for move `move_index`, if any.
    pub fn fault_for(&self, move_index: usize) -> Option<&Fault> {
        self.faults.get(&move_index)
    }

    /// Whether no fault is planned.
    pub fn is_empty(&self) -> bool {
        self.faults.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plan_lookup() {
        let p = FaultPlan::none()
            .on_move(3, Fault::FailMove)
            .on_move(5, Fault::ReadError);
        assert_eq!(p.fault_for(3), Some(&Fault::FailMove));
        assert_eq!(p.fault_for(4), None);
        assert_eq!(p.fault_for(5), Some(&Fault::ReadError));
        assert!(!p.is_empty());
        assert!(FaultPlan::none().is_empty());
    }
}
