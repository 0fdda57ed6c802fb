//! One module per subcommand.
pub mod model;
pub mod detect;
pub mod sim_study;

pub mod ids;
pub mod mock_servo;
pub mod servo;
