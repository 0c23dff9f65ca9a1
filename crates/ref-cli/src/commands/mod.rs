//! One module per subcommand.
pub mod bench;
pub mod bench_extract;
pub mod eval;
pub mod extract;
pub mod publish;
pub mod render;
pub mod scene;
pub mod train;
pub mod traj;
