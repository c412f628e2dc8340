//! idrag-drag
