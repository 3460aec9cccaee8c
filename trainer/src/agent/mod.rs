//! The DREAMer-VXS agent's own networks (SPEC section 3): the tanh-Gaussian actor and the
//! critic, both MLPs on the model state `s = [h; z]`.

pub mod actor;
pub mod critic;

pub use actor::{Actor, ActorSample};
pub use critic::Critic;
