//! The burn ↔ wgpu bridge: a burn wgpu tensor's storage as a wgpu buffer range, so the psac
//! kernels read and write the learner's tensors by device-side copies (no host round trip).

use burn::backend::wgpu::{CubeBackend, CubeTensor};
use burn::backend::Cube;
use burn::cubecl::wgpu::{AutoCompiler, WgpuServer};
use burn::tensor::{DType, Tensor};

/// A burn tensor's storage as a wgpu buffer range. Keep it alive until the work that uses
/// the range has been submitted (it pins the range and holds the tensor).
pub struct WgpuView {
    /// The buffer (a pool page: only `[offset, offset + size)` belongs to the tensor).
    pub buffer: wgpu::Buffer,
    /// Byte offset of the tensor.
    pub offset: u64,
    /// Bytes of the tensor.
    pub size: u64,
    _pin: Box<dyn std::any::Any>,
    _tensor: CubeTensor,
}

/// The wgpu buffer behind a contiguous float32 tensor on a burn wgpu device, after burn's
/// pending work on it has been submitted. `None` when the tensor lives elsewhere.
pub fn wgpu_view(t: &Tensor<2>) -> Option<WgpuView> {
    let [n, c] = t.dims();
    let fusion = t
        .clone()
        .without_autodiff()
        .try_into_primitive::<Cube>()
        .ok()?;
    let client = fusion.client.clone();
    let cube: CubeTensor = client.resolve_tensor_float::<CubeBackend>(fusion);
    if cube.dtype != DType::F32 || !cube.is_contiguous() {
        return None;
    }
    let managed = cube
        .client
        .get_resource::<WgpuServer<AutoCompiler>>(cube.handle.clone())
        .ok()?;
    cube.client.flush().ok()?;
    let r = managed.resource();
    let (buffer, offset) = (r.buffer.clone(), r.offset);
    Some(WgpuView {
        buffer,
        offset,
        size: (n * c * 4) as u64,
        _pin: Box::new(managed),
        _tensor: cube,
    })
}
