//! TODO(scenario)
