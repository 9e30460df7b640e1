//! One module per subcommand.

pub mod attention;
pub mod bench;
pub mod bench_envs;
pub mod collect;
pub mod compile;
pub mod eval;
pub mod forward;
pub mod import;
pub mod import_unimal;
pub mod list;
pub mod parity;
pub mod pipeline;
pub mod plot;
pub mod policy_bench;
pub mod policy_parity;
pub mod ppo_bench;
pub mod render;
pub mod rollout;
pub mod sim;
pub mod step;
pub mod train_bc;
pub mod train_division;
pub mod train_expert;
