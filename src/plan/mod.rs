//! plan: from anomaly scores (or frontiers) to a path. Clusters of anomalous
//! points → one 6-DoF view per cluster → merged, validated views → utility
//! with information gain → RRT* path through known-free space.

pub mod blind_cone;
pub mod clearance;
pub mod cluster;
pub mod rrt_star;
pub mod utility;
pub mod views;
