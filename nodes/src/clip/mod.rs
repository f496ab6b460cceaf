//! CLIP for n2p: OpenCLIP's tokenizer and image preprocessing (the towers run through ONNX
//! Runtime in a later change).

pub mod preprocess;
pub mod tokenizer;
