//! The driving domain (paper §4): the environment grid, bicycle dynamics,
//! reward features, the trajectory optimizer, per-environment trajectory
//! libraries, strategy classification, and the precompute with its cache.
//! Pure: no I/O except the cache module; progress goes to an observer the
//! caller passes in ([`progress`]).
//!
//! Layout, in the order data flows:
//!
//! | module | job |
//! |---|---|
//! | [`params`] | every constant, with its reason |
//! | [`env`] | the 21,216 environments of Table 1 |
//! | [`dynamics`] | the bicycle model, its integrator and the step's Jacobians |
//! | [`features`] | the five features, the constraints' violation, the normalisation |
//! | [`hypotheses`] | Θ and θ\* |
//! | [`objective`] | one problem: its stage costs, total cost and gradient |
//! | [`seeds`] | the optimizer's seeds, one per strategy |
//! | [`ilqr`], [`optimize`] | the control-limited iLQR solver (with a build for AVX2 + FMA, chosen at run time) and its entry point |
//! | [`library`] | the precompute: per environment, candidates and every θ's optimum |
//! | `library/goal_only.rs` | … the goal-only library, its rollouts, the normalisation's fixed point |
//! | `library/specific.rs` | … one interacting environment's candidates (`SpecificSearch`) |
//! | `library/specific/refine.rs` | … their refinement, blends and exact polish |
//! | `library/select.rs` | … every θ's optimum in an environment |
//! | `library/columns.rs` | … many rewards at once: 5-vectors held in columns |
//! | `library/validate.rs` | … the checks of θ\*'s optimum |
//! | [`strategy`] | classes and strategies (Fig. 1) |
//! | [`margins`] | how decisively each optimum wins against another strategy; ambiguity at δ |
//! | [`progress`] | how the precompute reports its progress |
//! | [`cache`] | the precompute's disk cache |
//! | [`gap`] | the optimality gap against a multi-start reference |
//! | [`describe`] | plain descriptions for the CLI's JSON and the admin API |

pub mod cache;
pub mod describe;
pub mod dynamics;
pub mod env;
pub mod features;
pub mod gap;
pub mod hypotheses;
pub mod ilqr;
pub mod library;
pub mod margins;
pub mod objective;
pub mod optimize;
pub mod params;
pub mod progress;
pub mod seeds;
pub mod strategy;
