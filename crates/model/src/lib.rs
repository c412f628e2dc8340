//! idrag-model
