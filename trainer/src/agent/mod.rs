//! The DREAMer-VXS agent (docs/design.md §6): the tanh-Gaussian actor and the critic, both MLPs
//! on the model state `s = [h; z]`, behaviour learning in imagination, acting in the
//! simulator, and the paper's Algorithm-1 training loop.

pub mod actor;
pub mod behaviour;
pub mod collect;
pub mod critic;
pub mod curves;
pub mod imagination_quality;
pub mod starts;
pub mod train;

pub use actor::{Actor, ActorSample};
pub use behaviour::{lambda_return, shield_imagined, Behaviour, BehaviourLosses, Imitation};
pub use collect::{evaluate, ActMode, Collector, Runner};
pub use critic::Critic;
pub use train::{AgentTrainer, Progress};
