//! Radiance fields: the network ([`net`]), ray marching and volume rendering with an occupancy
//! grid ([`render`]), and training with Adam ([`train`]). This is the CPU backend: the reference
//! a GPU backend is tested against, and what runs where no GPU exists.

pub mod eval;
pub mod gpu;
pub mod net;
pub mod render;
pub mod train;

#[cfg(test)]
mod gpu_tests;
