//! The study server's HTTP side: shared state (`state`), the domain and
//! plan with their scenes rendered once (`ready`), the route table
//! (`router`), start-up and graceful shutdown (`app`). Handlers live in the
//! other submodules and stay thin: parse, call `study` or `store`, render.

pub mod admin;
mod app;
mod assets;
mod entry;
pub mod error;
mod extract;
pub mod faults;
pub mod gzip;
pub mod limits;
mod participant;
pub mod plots;
mod ready;
mod router;
pub mod startup;
mod state;
pub mod svg;
mod templates;
pub mod texts;
pub mod tokens;

pub use app::{Application, PlanBuilder, Preparation};
pub use ready::{OPTION_LETTERS, Ready, TRAINING_SCENE, option_scene_id};
pub use router::{BODY_LIMIT, CONTENT_SECURITY_POLICY, router};
pub use state::{AppState, Inner};
