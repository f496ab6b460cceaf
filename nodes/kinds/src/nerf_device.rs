//! The `backend` parameter the NeRF kinds share (`nerf_train`, `render_depth`, `depth_extract`):
//! which device a node runs on, the resource class that follows from it, and the notes that say
//! why `auto` ran on the CPU. Adapters are probed only when such a node runs.

use std::collections::BTreeMap;

use n2p_engine::{KindParams, NodeContext, NodeError, ParamType, Resource, Value, kind_params};
use n2p_nerf_gpu::Gpu;

kind_params! {
    /// The device a NeRF kind runs on.
    pub struct BackendParams {
        /// `auto`: wgpu on a hardware GPU adapter if there is one, else the CPU backend; `gpu`: wgpu on any adapter, software ones (lavapipe) included; `cpu`: the CPU backend
        backend: String = (ParamType::Choice { options: vec!["auto".into(), "cpu".into(), "gpu".into()] }, Some(Value::Str("auto".into()))),
    }
}

/// `gpu` for `backend: gpu`, and for `auto` where a hardware adapter is found, so `--gpu-slots`
/// gates the node; `cpu` otherwise.
pub fn resource(params: &BTreeMap<String, Value>) -> Resource {
    let backend = BackendParams::from_values(params).map(|p| p.backend).unwrap_or_default();
    match backend.as_str() {
        "gpu" => Resource::Gpu,
        "cpu" => Resource::Cpu,
        _ if n2p_nerf_gpu::hardware_adapter().is_ok() => Resource::Gpu,
        _ => Resource::Cpu,
    }
}

/// The device the node's `backend` asks for (`doing`: "training", "rendering", for the notes):
/// `None` for the CPU. `gpu` without an adapter fails
/// with the adapter error; `auto` without a hardware one notes why and returns `None`.
pub fn choose(ctx: &NodeContext<'_>, device: &BackendParams, doing: &str) -> Result<Option<Gpu>, NodeError> {
    match device.backend.as_str() {
        "cpu" => Ok(None),
        "gpu" => Gpu::new(true).map(Some).map_err(|e| NodeError::failed_with_help(e.to_string(), "use backend `cpu` or `auto`")),
        // `auto` never falls back in silence: the note says why the CPU ran.
        _ => match Gpu::new(false) {
            Ok(g) => Ok(Some(g)),
            Err(e) => {
                ctx.note(format!("backend auto: {doing} on the CPU, as no GPU is usable: {e}"));
                Ok(None)
            }
        },
    }
}

/// What to do when the chosen GPU cannot take this field (too large for the kernels): `auto`
/// notes it and runs on the CPU (`Ok`), `gpu` fails.
pub fn unsupported(
    ctx: &NodeContext<'_>,
    device: &BackendParams,
    doing: &str,
    gpu: &Gpu,
    e: n2p_nerf_gpu::GpuError,
) -> Result<(), NodeError> {
    match (device.backend.as_str(), &e) {
        ("auto", n2p_nerf_gpu::GpuError::Unsupported(_) | n2p_nerf_gpu::GpuError::NotOnGpu(_)) => {
            ctx.note(format!("backend auto: {doing} on the CPU, as `{}` cannot run this field: {e}", gpu.info.name));
            Ok(())
        }
        _ => Err(NodeError::failed(format!("on the GPU `{}`: {e}", gpu.info.name))),
    }
}
