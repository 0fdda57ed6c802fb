//! One module per subcommand.

pub mod ids;
pub mod mock_servo;
pub mod servo;
