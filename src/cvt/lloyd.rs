//! TODO(lloyd)
