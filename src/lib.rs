//! `mvc`: the workspace's root package. It holds no code of its own: its `tests/` are the
//! cross-crate integration tests and its `benches/` the criterion benches. The product is in
//! [`mvc_infer`] (no_std inference and the consistency loss) and [`mvc_train`] (the trainer and
//! the `mvc` command line).

pub use mvc_infer;
pub use mvc_train;
