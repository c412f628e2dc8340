//! idrag-field
