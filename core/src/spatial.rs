//! Spatial index (k-nearest and radius queries) over kiddo.
