//! TODO(barrier)
