//! CLIP for n2p: OpenCLIP's tokenizer and image preprocessing, the two towers through ONNX
//! Runtime, the model registry and store, and patch fusion.

pub mod fuse;
pub mod models;
pub mod preprocess;
pub mod runtime;
pub mod textenc;
pub mod tokenizer;

#[cfg(test)]
mod open_clip_export_tests;
