//! The ops on Burn's autodiff decorator: the forward runs on the inner backend's op and
//! registers a backward step that calls the inner backend's backward ops (the pattern of
//! burn-autodiff's own `batch_norm_train`).
//!
//! The convolution's residual and ReLU are Burn's differentiable ops after the tracked
//! convolution (the inner backend's fused epilogue is for inference); BatchNorm's residual
//! and ReLU are part of its tracked op (a ResNet block ends in `relu(bn(·) + identity)`), as
//! the ReLU is of the stem's max pool.

use burn::backend::autodiff::NodeId;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, NodeGuard, Ops, OpsKind};
use burn::backend::ops::ConvOptions;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, AutodiffBackend};

use crate::backend::{OptionalTensor, PonNetOps, PoolWindow};

/// Backward of a convolution with a bias: parents `x`, `weight`, `bias`.
#[derive(Debug)]
struct ConvWithBias;

/// Backward of a convolution without a bias: parents `x`, `weight`.
#[derive(Debug)]
struct ConvNoBias;

/// What the convolution's backward keeps: its input, its weight and the options.
type ConvState<B> = (
    <B as burn::backend::BackendTypes>::FloatTensorPrimitive,
    <B as burn::backend::BackendTypes>::FloatTensorPrimitive,
    ConvOptions<2>,
);

/// Registers `dx` and `dW` for the parents that need them.
fn conv_grads<B: PonNetOps>(
    [node_x, node_weight]: [Option<NodeId>; 2],
    (x, weight, options): ConvState<B>,
    grad: &FloatTensor<B>,
    grads: &mut Gradients,
) {
    if let Some(id) = node_x {
        let dx = B::conv_input_backward(x.clone(), weight.clone(), grad.clone(), options.clone());
        grads.register::<B>(id, dx);
    }
    if let Some(id) = node_weight {
        let dw = B::conv_weight_backward(x, weight, grad.clone(), options);
        grads.register::<B>(id, dw);
    }
}

impl<B: PonNetOps> Backward<B, 3> for ConvWithBias {
    type State = ConvState<B>;

    fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node_x, node_weight, node_bias] = ops.parents;
        let grad = grads.consume::<B>(&ops.node);
        conv_grads::<B>(
            [node_x.map(|n| n.id), node_weight.map(|n| n.id)],
            ops.state,
            &grad,
            grads,
        );
        if let Some(node) = node_bias {
            grads.register::<B>(node.id, B::conv_bias_backward(grad));
        }
    }
}

impl<B: PonNetOps> Backward<B, 2> for ConvNoBias {
    type State = ConvState<B>;

    fn backward(self, ops: Ops<Self::State, 2>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node_x, node_weight] = ops.parents;
        let grad = grads.consume::<B>(&ops.node);
        conv_grads::<B>(
            [node_x.map(|n| n.id), node_weight.map(|n| n.id)],
            ops.state,
            &grad,
            grads,
        );
    }
}

/// The graph nodes of a convolution's inputs: `x`, `weight` and, with a bias, `bias`.
enum Nodes {
    Two([NodeGuard; 2]),
    Three([NodeGuard; 3]),
}

impl From<[NodeGuard; 3]> for Nodes {
    fn from(n: [NodeGuard; 3]) -> Self {
        Self::Three(n)
    }
}

/// Backward of BatchNorm with batch statistics (and a ReLU): parents `x`, `γ`, `β`.
#[derive(Debug)]
struct NormTrain;

/// Backward of BatchNorm with batch statistics plus a residual (and a ReLU): parents `x`,
/// `γ`, `β`, `residual`.
#[derive(Debug)]
struct NormTrainResidual;

/// What BatchNorm's backward keeps: input, γ, batch mean, batch variance, the output when a
/// ReLU ended the forward, ε.
type NormState<B> = (
    FloatTensor<B>,
    FloatTensor<B>,
    FloatTensor<B>,
    FloatTensor<B>,
    Option<FloatTensor<B>>,
    f64,
);

/// Registers the gradients of the parents that need them: `x`, `γ`, `β` and, when present,
/// the residual.
fn norm_grads<B: PonNetOps>(
    parents: &[Option<NodeId>],
    (x, gamma, mean, variance, relu_output, epsilon): NormState<B>,
    grad: FloatTensor<B>,
    grads: &mut Gradients,
) {
    let (dx, dgamma, dbeta, dz) =
        B::norm_train_backward(x, gamma, mean, variance, relu_output.into(), epsilon, grad);
    for (node, g) in parents.iter().zip([dx, dgamma, dbeta, dz]) {
        if let Some(id) = node {
            grads.register::<B>(*id, g);
        }
    }
}

impl<B: PonNetOps> Backward<B, 3> for NormTrain {
    type State = NormState<B>;

    fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let grad = grads.consume::<B>(&ops.node);
        let parents = ops.parents.map(|n| n.map(|n| n.id));
        norm_grads::<B>(&parents, ops.state, grad, grads);
    }
}

impl<B: PonNetOps> Backward<B, 4> for NormTrainResidual {
    type State = NormState<B>;

    fn backward(self, ops: Ops<Self::State, 4>, grads: &mut Gradients, _: &mut Checkpointer) {
        let grad = grads.consume::<B>(&ops.node);
        let parents = ops.parents.map(|n| n.map(|n| n.id));
        norm_grads::<B>(&parents, ops.state, grad, grads);
    }
}

/// Backward of `maxpool(relu(x))`: parent `x`.
#[derive(Debug)]
struct MaxPoolRelu;

impl<B: PonNetOps> Backward<B, 1> for MaxPoolRelu {
    /// The pool's input and windows.
    type State = (FloatTensor<B>, PoolWindow);

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node] = ops.parents;
        let grad = grads.consume::<B>(&ops.node);
        if let Some(node) = node {
            let (x, window) = ops.state;
            grads.register::<B>(node.id, B::max_pool_relu_backward(x, grad, window));
        }
    }
}

/// `output` as the result of `op` on `nodes`: with `state` kept for the backward pass when
/// a parent is tracked, as an untracked result otherwise.
fn record<B: PonNetOps, C: CheckpointStrategy, O: Backward<B, N>, const N: usize>(
    op: O,
    nodes: [NodeGuard; N],
    state: O::State,
    output: FloatTensor<B>,
) -> FloatTensor<Autodiff<B, C>> {
    match op.prepare::<C>(nodes).compute_bound().stateful() {
        OpsKind::Tracked(prep) => prep.finish(state, output),
        OpsKind::UnTracked(prep) => prep.finish(output),
    }
}

impl<B: PonNetOps, C: CheckpointStrategy> PonNetOps for Autodiff<B, C> {
    fn conv_forward(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: OptionalTensor<Self>,
        residual: OptionalTensor<Self>,
        options: ConvOptions<2>,
        relu: bool,
    ) -> FloatTensor<Self> {
        // The node guards are taken before the primitives are consumed.
        let (nodes, bias) = match bias.into_option() {
            Some(b) => (
                [x.node(), weight.node(), b.node()].into(),
                Some(b.into_primitive()),
            ),
            None => (Nodes::Two([x.node(), weight.node()]), None),
        };
        let (x, w) = (x.into_primitive(), weight.into_primitive());
        let state = (x.clone(), w.clone(), options.clone());
        let y = B::conv_forward(x, w, bias.into(), OptionalTensor::Absent, options, false);
        let y = match nodes {
            Nodes::Three(n) => record::<B, C, _, 3>(ConvWithBias, n, state, y),
            Nodes::Two(n) => record::<B, C, _, 2>(ConvNoBias, n, state, y),
        };
        crate::backend::epilogue::<Self>(y, residual.into_option(), relu)
    }

    fn norm_train(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        residual: OptionalTensor<Self>,
        epsilon: f64,
        relu: bool,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        let nodes = [x.node(), gamma.node(), beta.node()];
        let (residual_node, residual) = match residual.into_option() {
            Some(r) => (Some(r.node()), Some(r.into_primitive())),
            None => (None, None),
        };
        let (x, gamma, beta) = (
            x.into_primitive(),
            gamma.into_primitive(),
            beta.into_primitive(),
        );
        let (y, mean, variance) = B::norm_train(
            x.clone(),
            gamma.clone(),
            beta,
            residual.into(),
            epsilon,
            relu,
        );
        let state = (
            x,
            gamma,
            mean.clone(),
            variance.clone(),
            relu.then(|| y.clone()),
            epsilon,
        );
        let output = match residual_node {
            Some(r) => {
                let [nx, ng, nb] = nodes;
                record::<B, C, _, 4>(NormTrainResidual, [nx, ng, nb, r], state, y)
            }
            None => record::<B, C, _, 3>(NormTrain, nodes, state, y),
        };
        (output, Self::from_inner(mean), Self::from_inner(variance))
    }

    fn max_pool_relu(x: FloatTensor<Self>, window: PoolWindow) -> FloatTensor<Self> {
        let nodes = [x.node()];
        let x = x.into_primitive();
        let y = B::max_pool_relu(x.clone(), window);
        record::<B, C, _, 1>(MaxPoolRelu, nodes, (x, window), y)
    }
}
