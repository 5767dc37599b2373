//! Automatic cleaning: outliers, down-sampling, ground, vegetation, plant component.
