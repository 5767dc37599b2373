//! Synthetic plants with exact ground truth.
