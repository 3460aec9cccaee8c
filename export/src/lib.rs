//! vxs-export: checkpoint -> quantised model file for `vxs-runtime`.
