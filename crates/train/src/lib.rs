//! idrag-train
