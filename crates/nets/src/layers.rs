//! Building blocks with PyTorch parameter names (`weight`, `bias`, `running_mean`, `running_var`),
//! run through libtorch's fallible ops so that every forward returns a typed error instead of panicking.

use crate::error::{NetsError, Result};
use tch::Tensor;
use tch::nn::init::{FanInOut, NonLinearity, NormalOrUniform};
use tch::nn::{self, Init};

/// Batch-norm momentum of PyTorch's `nn.BatchNorm2d` (running stats update factor).
pub const BN_MOMENTUM: f64 = 0.1;
/// Batch-norm epsilon of PyTorch's `nn.BatchNorm2d`.
pub const BN_EPS: f64 = 1e-5;

/// torchvision's ResNet convolution init: Kaiming normal, fan-out, ReLU gain.
pub(crate) const KAIMING_FAN_OUT: Init = Init::Kaiming {
    dist: NormalOrUniform::Normal,
    fan: FanInOut::FanOut,
    non_linearity: NonLinearity::ReLU,
};

/// PyTorch's default init of `nn.Conv2d`/`nn.Linear` weights and biases: U(-1/sqrt(fan_in), 1/sqrt(fan_in)).
pub(crate) fn torch_default_bound(fan_in: i64) -> Init {
    let bound = 1.0 / (fan_in.max(1) as f64).sqrt();
    Init::Uniform {
        lo: -bound,
        up: bound,
    }
}

/// How a convolution pads its input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Pad {
    /// Zero padding by the convolution itself.
    Zeros,
    /// Reflection padding before an unpadded convolution (monodepth2's `Conv3x3`).
    Reflect,
}

/// A 2-D convolution `y = W * x + b` with square kernel, stride and padding.
#[derive(Debug)]
pub(crate) struct Conv2d {
    pub(crate) weight: Tensor,
    pub(crate) bias: Option<Tensor>,
    stride: i64,
    padding: i64,
    pad: Pad,
}

/// Options of [`conv2d`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct ConvSpec {
    pub(crate) kernel: i64,
    pub(crate) stride: i64,
    pub(crate) padding: i64,
    pub(crate) bias: bool,
    pub(crate) pad: Pad,
    /// Weight init; `None` means PyTorch's default.
    pub(crate) init: Option<Init>,
    /// Whether the variables are trainable (false: frozen, excluded from optimisers).
    pub(crate) trainable: bool,
}

impl ConvSpec {
    /// A bias-free zero-padded convolution with torchvision's ResNet init.
    pub(crate) fn resnet(kernel: i64, stride: i64, padding: i64) -> Self {
        ConvSpec {
            kernel,
            stride,
            padding,
            bias: false,
            pad: Pad::Zeros,
            init: Some(KAIMING_FAN_OUT),
            trainable: true,
        }
    }
}

/// Creates variable `p/name`, trainable or frozen.
pub(crate) fn new_var(
    p: &nn::Path,
    name: &str,
    dims: &[i64],
    init: Init,
    trainable: bool,
) -> Result<Tensor> {
    if trainable {
        Ok(p.f_var(name, dims, init)?)
    } else {
        let t = nn::f_init(init, dims, p.device(), tch::Kind::Float)?;
        Ok(p.add(name, t, false))
    }
}

/// Creates `p/weight` (C_out, C_in, k, k) and optionally `p/bias` (C_out).
pub(crate) fn conv2d(p: &nn::Path, c_in: i64, c_out: i64, spec: ConvSpec) -> Result<Conv2d> {
    let fan_in = c_in * spec.kernel * spec.kernel;
    let w_init = spec.init.unwrap_or(torch_default_bound(fan_in));
    let weight = new_var(
        p,
        "weight",
        &[c_out, c_in, spec.kernel, spec.kernel],
        w_init,
        spec.trainable,
    )?;
    let bias = if spec.bias {
        Some(new_var(
            p,
            "bias",
            &[c_out],
            torch_default_bound(fan_in),
            spec.trainable,
        )?)
    } else {
        None
    };
    Ok(Conv2d {
        weight,
        bias,
        stride: spec.stride,
        padding: spec.padding,
        pad: spec.pad,
    })
}

impl Conv2d {
    /// (B, C_in, H, W) -> (B, C_out, H', W').
    pub(crate) fn forward(&self, xs: &Tensor) -> Result<Tensor> {
        match self.pad {
            Pad::Zeros => Ok(xs.f_conv2d(
                &self.weight,
                self.bias.as_ref(),
                [self.stride, self.stride],
                [self.padding, self.padding],
                [1, 1],
                1,
            )?),
            Pad::Reflect => {
                let p = self.padding;
                let padded = xs.f_reflection_pad2d([p, p, p, p])?;
                Ok(padded.f_conv2d(
                    &self.weight,
                    self.bias.as_ref(),
                    [self.stride, self.stride],
                    [0, 0],
                    [1, 1],
                    1,
                )?)
            }
        }
    }
}

/// 2-D batch normalisation `y = (x - mean) / sqrt(var + eps) * weight + bias`, batch statistics in
/// training (running statistics updated with momentum 0.1), running statistics otherwise.
#[derive(Debug)]
pub(crate) struct BatchNorm2d {
    weight: Tensor,
    bias: Tensor,
    running_mean: Tensor,
    running_var: Tensor,
}

/// Creates `p/{weight,bias,running_mean,running_var}` (C) initialised as PyTorch does (1, 0, 0, 1).
pub(crate) fn batch_norm2d(p: &nn::Path, c: i64) -> Result<BatchNorm2d> {
    Ok(BatchNorm2d {
        weight: p.f_var("weight", &[c], Init::Const(1.0))?,
        bias: p.f_var("bias", &[c], Init::Const(0.0))?,
        running_mean: p.f_zeros_no_train("running_mean", &[c])?,
        running_var: p.f_ones_no_train("running_var", &[c])?,
    })
}

impl BatchNorm2d {
    /// (B, C, H, W) -> (B, C, H, W).
    pub(crate) fn forward_t(&self, xs: &Tensor, train: bool) -> Result<Tensor> {
        Ok(xs.f_batch_norm(
            Some(&self.weight),
            Some(&self.bias),
            Some(&self.running_mean),
            Some(&self.running_var),
            train,
            BN_MOMENTUM,
            BN_EPS,
            true,
        )?)
    }
}

/// A fully connected layer `y = x W^T + b`.
#[derive(Debug)]
pub(crate) struct Linear {
    pub(crate) weight: Tensor,
    pub(crate) bias: Tensor,
}

/// Creates `p/weight` (out, in) and `p/bias` (out) with PyTorch's default init.
pub(crate) fn linear(p: &nn::Path, d_in: i64, d_out: i64) -> Result<Linear> {
    Ok(Linear {
        weight: p.f_var("weight", &[d_out, d_in], torch_default_bound(d_in))?,
        bias: p.f_var("bias", &[d_out], torch_default_bound(d_in))?,
    })
}

impl Linear {
    /// (..., in) -> (..., out).
    pub(crate) fn forward(&self, xs: &Tensor) -> Result<Tensor> {
        Ok(xs.f_linear(&self.weight, Some(&self.bias))?)
    }
}

/// Leaky ReLU `max(x, slope * x)` for `0 <= slope < 1`.
pub(crate) fn leaky_relu(xs: &Tensor, slope: f64) -> Result<Tensor> {
    let neg = xs.f_mul_scalar(slope)?;
    Ok(xs.f_maximum(&neg)?)
}

/// Checks that `xs` has `dims` dimensions; returns its size.
pub(crate) fn check_dims(
    xs: &Tensor,
    arg: &'static str,
    dims: usize,
    expected: &str,
) -> Result<Vec<i64>> {
    let size = xs.size();
    if size.len() != dims {
        return Err(NetsError::Shape {
            arg,
            expected: expected.to_string(),
            got: size,
        });
    }
    Ok(size)
}

/// Checks a (B, C, H, W) image-like tensor: `channels` channels, H and W positive multiples of `multiple`.
pub(crate) fn check_image(
    xs: &Tensor,
    arg: &'static str,
    channels: i64,
    multiple: i64,
) -> Result<Vec<i64>> {
    let expected =
        format!("(B, {channels}, H, W) with B >= 1 and H, W positive multiples of {multiple}");
    let size = check_dims(xs, arg, 4, &expected)?;
    let ok = size[0] >= 1
        && size[1] == channels
        && size[2] > 0
        && size[3] > 0
        && size[2] % multiple == 0
        && size[3] % multiple == 0;
    if !ok {
        return Err(NetsError::Shape {
            arg,
            expected,
            got: size,
        });
    }
    if xs.kind() != tch::Kind::Float {
        return Err(NetsError::Dtype {
            arg,
            got: format!("{:?}", xs.kind()),
        });
    }
    Ok(size)
}
