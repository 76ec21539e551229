//! Training the shape and pose networks (SPEC section 5).

pub mod batch;
pub mod config;
pub mod hypotheses;
pub mod prior;
pub mod rng;
pub mod run;
pub mod scoring;
pub mod starts;
pub mod trainer;
pub mod views;
