//! PonNet's attention modules.
//!
//! - [`AttentionBranch`]: ABN's attention branch on the layer3 feature map: branch logits
//!   for the branch loss, an attention map `a_k`, and the weighted features `(1 + a_k) ⊙ f_k`.
//! - [`SelfAttentionFusion`]: the learned per-sample weighting `α` of the RGB and depth
//!   features in the perception branch.

#![warn(missing_docs)]

mod branch;
mod fusion;

pub use branch::{AttentionBranch, AttentionBranchConfig, AttentionOutput, PreActBlock};
pub use fusion::{FusionOutput, SelfAttentionFusion, SelfAttentionFusionConfig};
