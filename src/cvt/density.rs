//! TODO(density)
