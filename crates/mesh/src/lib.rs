//! idrag-mesh
