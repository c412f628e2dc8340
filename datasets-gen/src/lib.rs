//! idrag-datasets
