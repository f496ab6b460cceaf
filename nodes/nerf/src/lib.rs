//! Radiance fields: the network ([`net`], one sample at a time: the reference), the same network
//! over batches on SIMD kernels ([`batch`], [`simd`]: what the CPU backend trains with), ray
//! marching and volume rendering with an occupancy grid ([`render`]), and training with Adam
//! ([`train`], from the state [`views`] reads off the views, with the learned [`background`] of
//! views without masks; [`gpu`] for the wgpu loop). The CPU backend is the reference a GPU backend is
//! tested against, and what runs where no GPU exists.

pub mod background;
pub mod batch;
pub mod eval;
pub mod gpu;
pub mod net;
pub mod render;
pub mod simd;
pub mod train;
pub mod views;

#[cfg(test)]
mod gpu_tests;
