//! Point-cloud operations and space carving, on the CPU, parallel where it pays.

pub mod carve;
pub mod pointcloud;

pub use carve::{CarveView, DepthConvention, Grid, carve};
pub use pointcloud::{Knn, PointCloud, crop, percentile_bounds, statistical_outlier_removal, voxel_downsample};
