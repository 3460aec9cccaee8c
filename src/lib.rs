//! Root package of the dreamer-vxs workspace: it only hosts the end-to-end tests in
//! `tests/` and the criterion benches in `benches/`.
