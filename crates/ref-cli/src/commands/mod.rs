//! One module per subcommand.
pub mod bench;
pub mod publish;
pub mod render;
pub mod scene;
pub mod traj;
