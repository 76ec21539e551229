//! Evaluation as the paper measures it (SPEC section 7): [`score`] runs a [`predict::Predictor`]
//! (a training checkpoint or a `.mvc` blob) on a dataset split, after the frame alignment of
//! [`align`], with bootstrap confidence intervals over objects ([`bootstrap`]), beside the mean-shape [`baseline`]; [`report`] writes it up beside the paper's numbers ([`paper`]).

pub mod align;
pub mod baseline;
pub mod bootstrap;
pub mod figures;
pub mod paper;
pub mod predict;
pub mod report;
pub mod score;
