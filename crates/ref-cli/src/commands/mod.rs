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
#[cfg(feature = "train")]
pub mod train;
#[cfg(not(feature = "train"))]
#[path = "train_missing.rs"]
pub mod train;
pub mod traj;
