//! One module per subcommand.
pub mod bench;
pub mod conditions;
pub mod eval;
pub mod extract;
pub mod methods;
pub mod publish;
pub mod render;
pub mod scene;
pub mod shell;
pub mod train;
pub mod traj;
