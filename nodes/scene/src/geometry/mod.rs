//! Point-cloud operations, space carving and solid voxel models, on the CPU, parallel where it
//! pays.

pub mod carve;
pub mod pointcloud;
pub mod region;
pub mod smooth;
pub mod solid;

pub use carve::{CarveView, DepthConvention, Grid, carve};
pub use pointcloud::{Knn, PointCloud, crop, percentile_bounds, statistical_outlier_removal, voxel_downsample};
pub use solid::{CellSpan, FusionOptions, Solid, SurfaceFace};
