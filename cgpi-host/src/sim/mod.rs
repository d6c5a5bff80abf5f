//! The closed-loop navigation simulator: worlds (navigation graphs and
//! episodes), the simulated backbone and perception, the methods compared,
//! closed-loop runs, and the evaluation metrics of `method.md` §7.

pub mod agent;
pub mod commands;
pub mod eval;
pub mod metrics;
pub mod run;
pub mod tent;
pub mod world;
