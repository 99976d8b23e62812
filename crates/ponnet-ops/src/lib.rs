//! PonNet's convolution, BatchNorm and stem pool as Burn backend-extension ops.
//!
//! [`conv2d`], [`batch_norm_train`] and [`max_pool_relu`] are the calls the layers make on
//! every device (and [`adam_step`] the optimiser's): on Flex (with or without autodiff) they
//! run the host kernels of [`conv`], [`norm`] and [`pool`] through the [`PonNetOps`]
//! extension, with their own backward passes in training; on every other device (NdArray,
//! wgpu) they are Burn's own ops.
//!
//! ```
//! use burn::backend::ops::ConvOptions;
//! use burn::tensor::{Device, Tensor};
//!
//! let device = Device::flex();
//! let x = Tensor::<4>::ones([1, 3, 8, 8], &device);
//! let w = Tensor::<4>::ones([4, 3, 3, 3], &device);
//! let options = ConvOptions::new([1, 1], [1, 1], [1, 1], 1);
//! let y = ponnet_ops::conv2d(x, w, None, options, ponnet_ops::Fused::relu()); // [1, 4, 8, 8]
//! assert_eq!(y.dims(), [1, 4, 8, 8]);
//! ```

#![warn(missing_docs)]

pub mod adam;
pub mod allocator;
#[cfg(feature = "autodiff")]
mod autodiff;
mod backend;
pub mod conv;
mod direct;
pub mod isa;
pub mod norm;
pub mod pool;
mod strided;
mod tensor;
#[cfg(test)]
mod test_values;
mod winograd;

pub use adam::AdamStep;
pub use allocator::{Allocator, keep_freed_buffers};
pub use backend::{OptionalTensor, PonNetOps, PoolWindow};
pub use isa::{Isa, limit_isa};
pub use tensor::{
    BatchNormTrain, Fused, adam_step, batch_norm_train, conv2d, conv2d_transformed, max_pool_relu,
    runs_extension, transform_kernels, with_burn_ops,
};
