//! mock_hw
