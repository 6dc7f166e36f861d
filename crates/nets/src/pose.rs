//! The pose network (Section 3.B): a ResNet-18 on stacked consecutive pairs, two fully connected
//! layers, a per-pair initial-pose head, a 2-layer bidirectional LSTM over the snippet's pairs and a
//! 6-DoF regressor; plus SfMLearner-style explainability masks per pair.

use crate::decoder::{Decoder, DecoderConfig};
use crate::error::{NetsError, Result};
use crate::layers::{Linear, check_dims, linear};
use crate::lstm::{BiLstm, LstmConfig};
use crate::motion::{FLOW_CELLS, FLOW_FEATURES, cell_flow};
use crate::resnet::{ENCODER_STRIDE, EncoderConfig, NUM_FEATURES, ResNetEncoder};
use tch::{Device, Tensor, nn};

/// Degrees of freedom of a pose `[wx, wy, wz, tx, ty, tz]` (axis-angle + translation).
pub const POSE_DOF: i64 = 6;
/// Scale applied to the regressed poses (SfMLearner / monodepth2: 0.01).
pub const POSE_SCALE: f64 = 0.01;
/// The paper's dropout rate.
pub const DEFAULT_DROPOUT: f64 = 0.3;
/// The paper's LSTM hidden units per direction.
pub const DEFAULT_LSTM_HIDDEN: i64 = 1000;
/// The paper's LSTM layers.
pub const DEFAULT_LSTM_LAYERS: i64 = 2;
/// Frames stacked per pair.
const FRAMES_PER_PAIR: i64 = 2;

/// Configuration of a [`PoseNet`]. Read from TOML, missing fields take [`PoseNetConfig::default`]'s
/// values, but a partial `[encoder]` table takes [`EncoderConfig::default`]'s for its missing fields
/// (ResNet-50, one frame): write `layers = 18` and `in_frames = 2` there.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PoseNetConfig {
    /// The pair encoder; its `in_frames` must be 2 (ResNet-18 in the paper).
    pub encoder: EncoderConfig,
    /// Width of the two fully connected layers after global average pooling.
    pub feature_dim: i64,
    /// Dropout after each fully connected layer (training only).
    pub dropout: f64,
    /// LSTM hidden units per direction.
    pub lstm_hidden: i64,
    /// LSTM layers (bidirectional); 0 = no LSTM and no initial-pose head: each pair's pose is
    /// regressed from its own features, SfMLearner's pose CNN.
    pub lstm_layers: i64,
    /// Whether the network predicts explainability masks.
    pub predict_masks: bool,
    /// The explainability-mask decoder (`out_channels` forced to 1), used when `predict_masks`.
    pub mask_decoder: DecoderConfig,
    /// Scale of the regressed poses.
    pub pose_scale: f64,
    /// When set, the rotation part `[wx, wy, wz]` is scaled by this instead of `pose_scale` (the
    /// translation keeps `pose_scale`): `p = [r_s w, pose_scale t]` of the regressor's `[w, t]`. With
    /// Adam, a regressor's outputs move by about `lr * scale` per step, so a larger rotation scale
    /// lets the rotation reach its size (about 0.01 rad on KITTI) in fewer steps. Default `None`.
    pub rotation_scale: Option<f64>,
    /// When set, the last layer (`regressor`) starts with zero weights and the bias
    /// `p0 / pose_scale`, so every pose starts at exactly `p0` (`[wx, wy, wz, tx, ty, tz]`) for every
    /// input: no direction of motion is favoured by the random initialisation beyond `p0`. The
    /// layer's random draws are still made and discarded, so every other parameter is as without
    /// it. Default `None` (PyTorch's default initialisation, as SfMLearner and monodepth2).
    pub initial_pose: Option<[f64; POSE_DOF as usize]>,
    /// When true, each pair's [`crate::cell_flow`] features ([`crate::FLOW_FEATURES`] coarse
    /// Lucas-Kanade flows, parameter-free) are concatenated to the pooled encoder features before
    /// the first fully connected layer: `f = relu(fc1([pool(enc(I_i, I_i+1)), flow(I_i, I_i+1)]))`.
    /// Not in the paper (an option of this project, after Costante et al. 2016). Default false.
    pub flow_features: bool,
    /// When true, the network also reads a depth map of every frame ([`PoseNet::forward_with`]):
    /// each pair's [`depth_cells`] features ([`DEPTH_FEATURES`], the cell means of `ln D` of both
    /// frames, without gradient) are concatenated to the pooled features before `fc1`, beside the
    /// flow features. With the ground at a known height in every frame, the depth map tells the
    /// regressor the scene's scale in the depth's unit, which the sideways motion of a camera ahead
    /// of its axle needs (`t_x = L yaw`). Not in the paper. Default false.
    pub depth_features: bool,
}

impl Default for PoseNetConfig {
    /// The paper's: ResNet-18 on pairs, features 512, dropout 0.3, BiLSTM 2 x 1000, masks, scale 0.01.
    fn default() -> Self {
        PoseNetConfig {
            encoder: EncoderConfig {
                layers: 18,
                in_frames: FRAMES_PER_PAIR,
                base_width: 64,
            },
            feature_dim: 512,
            dropout: DEFAULT_DROPOUT,
            lstm_hidden: DEFAULT_LSTM_HIDDEN,
            lstm_layers: DEFAULT_LSTM_LAYERS,
            predict_masks: true,
            mask_decoder: DecoderConfig::default(),
            pose_scale: POSE_SCALE,
            rotation_scale: None,
            initial_pose: None,
            flow_features: false,
            depth_features: false,
        }
    }
}

impl PoseNetConfig {
    /// A small one (ResNet-18 of width 8, features 32, LSTM 2 x 16, tiny mask decoder) for tests.
    pub fn tiny() -> Self {
        PoseNetConfig {
            encoder: EncoderConfig {
                layers: 18,
                in_frames: FRAMES_PER_PAIR,
                base_width: 8,
            },
            feature_dim: 32,
            dropout: DEFAULT_DROPOUT,
            lstm_hidden: 16,
            lstm_layers: DEFAULT_LSTM_LAYERS,
            predict_masks: true,
            mask_decoder: DecoderConfig::tiny(),
            pose_scale: POSE_SCALE,
            rotation_scale: None,
            initial_pose: None,
            flow_features: false,
            depth_features: false,
        }
    }
}

/// Cells of the grid the log depth is averaged over, (rows, columns): the flow's grid.
pub const DEPTH_CELLS: (i64, i64) = FLOW_CELLS;
/// Depth features per pair: two frames times `rows * columns` = 96.
pub const DEPTH_FEATURES: i64 = FRAMES_PER_PAIR * DEPTH_CELLS.0 * DEPTH_CELLS.1;
/// Depths below this are clamped before the log.
const DEPTH_FLOOR: f64 = 1e-6;

/// The depth features (B (L-1), [`DEPTH_FEATURES`]) of a snippet's depth maps `depth`
/// (B, L, 1, H, W), H and W at least the grid's: for pair `i` and cell `c` of a
/// [`DEPTH_CELLS`] grid (adaptive average pooling), `[mean_c ln D_i, mean_c ln D_i+1]`, ordered
/// frame, then cells row-major, with `D` clamped to at least 1e-6. Computed without gradient.
pub fn depth_cells(depth: &Tensor) -> Result<Tensor> {
    let expected = format!("(B, L, 1, H, W) with L >= 2 and H, W >= {:?}", DEPTH_CELLS);
    let size = check_dims(depth, "depth", 5, &expected)?;
    let (b, l, h, w) = (size[0], size[1], size[3], size[4]);
    if b < 1 || l < 2 || size[2] != 1 || h < DEPTH_CELLS.0 || w < DEPTH_CELLS.1 {
        return Err(NetsError::Shape {
            arg: "depth",
            expected,
            got: size,
        });
    }
    tch::no_grad(|| -> Result<Tensor> {
        let cells = depth
            .f_reshape([b * l, 1, h, w])?
            .f_clamp_min(DEPTH_FLOOR)?
            .f_log()?
            .f_adaptive_avg_pool2d([DEPTH_CELLS.0, DEPTH_CELLS.1])?
            .f_reshape([b, l, DEPTH_CELLS.0 * DEPTH_CELLS.1])?;
        let n = l - 1;
        Ok(
            Tensor::f_cat(&[&cells.f_narrow(1, 0, n)?, &cells.f_narrow(1, 1, n)?], 2)?
                .f_reshape([b * n, DEPTH_FEATURES])?,
        )
    })
}

/// `[r, r, r, t, t, t]`: the factor on each regressed DoF (`rotation_scale` or `pose_scale`, then
/// `pose_scale`).
fn dof_scales(config: &PoseNetConfig) -> [f64; POSE_DOF as usize] {
    let t = config.pose_scale;
    let r = config.rotation_scale.unwrap_or(t);
    [r, r, r, t, t, t]
}

/// [`dof_scales`] with the rotation's factor times `gate`, as a (6,) f32 tensor on `device`.
fn gated_scales(config: &PoseNetConfig, gate: f64, device: Device) -> Result<Tensor> {
    let mut s = dof_scales(config);
    for v in &mut s[..3] {
        *v *= gate;
    }
    Ok(Tensor::from_slice(&s.map(|v| v as f32)).f_to_device(device)?)
}

/// What [`PoseNet::forward_t`] returns for a snippet of `L` frames.
#[derive(Debug)]
pub struct PoseOutput {
    /// Pose of each consecutive pair (frame i, frame i+1), (B, L-1, 6), `[wx, wy, wz, tx, ty, tz]`.
    pub poses: Tensor,
    /// The per-pair head's initial estimates fed to the LSTM, (B, L-1, 6).
    pub initial_poses: Tensor,
    /// Sigmoid explainability masks per pair at scales 0..3, (B, L-1, H/2^s, W/2^s); empty when
    /// the network has no mask decoder.
    pub masks: Vec<Tensor>,
}

/// The CNN + BiLSTM pose network.
///
/// For a snippet (B, L, 3, H, W) in [0, 1], pair `i` stacks frames i and i+1 along channels,
/// `x_i` (B(L-1), 6, H, W). Then `f_i = drop(relu(fc2(drop(relu(fc1(gap(layer4(x_i))))))))`,
/// the initial pose `q_i = 0.01 * init_pose(f_i)`, the LSTM input `[f_i, q_{i-1}]` with `q_{-1} = 0`,
/// `h = BiLSTM(...)` over i = 0..L-2 and `p_i = 0.01 * regressor(h_i)`. Masks come from a decoder on
/// the pair's encoder features. Parameters: `encoder.*` (torchvision names, conv1 with 6 input
/// channels), `fc1`, `fc2`, `init_pose`, `lstm.*` (nn.LSTM names), `regressor`, `mask_decoder.*`.
#[derive(Debug)]
pub struct PoseNet {
    encoder: ResNetEncoder,
    fc1: Linear,
    fc2: Linear,
    /// The per-pair initial-pose head and the BiLSTM (absent with `lstm_layers = 0`).
    recurrent: Option<(Linear, BiLstm)>,
    regressor: Linear,
    mask_decoder: Option<Decoder>,
    /// [`gated_scales`] at `rotation_gate`.
    scales: Tensor,
    /// The factor in [0, 1] on the rotation outputs ([`PoseNet::set_rotation_gate`]); 1 when built.
    rotation_gate: f64,
    config: PoseNetConfig,
}

impl PoseNet {
    /// Creates the network's variables under `path`.
    pub fn new(path: &nn::Path, config: &PoseNetConfig) -> Result<Self> {
        if config.encoder.in_frames != FRAMES_PER_PAIR {
            return Err(NetsError::Config {
                field: "encoder.in_frames",
                reason: format!(
                    "{} (the pose net stacks pairs: 2)",
                    config.encoder.in_frames
                ),
            });
        }
        if config.feature_dim < 1 {
            return Err(NetsError::Config {
                field: "feature_dim",
                reason: format!("{} < 1", config.feature_dim),
            });
        }
        if !(0.0..1.0).contains(&config.dropout) {
            return Err(NetsError::Config {
                field: "dropout",
                reason: format!("{} not in [0, 1)", config.dropout),
            });
        }
        let encoder = ResNetEncoder::new(&(path / "encoder"), &config.encoder)?;
        let ch = encoder.feature_channels();
        let flow_dim = if config.flow_features {
            FLOW_FEATURES
        } else {
            0
        };
        let depth_dim = if config.depth_features {
            DEPTH_FEATURES
        } else {
            0
        };
        let fc1 = linear(
            &(path / "fc1"),
            ch[NUM_FEATURES - 1] + flow_dim + depth_dim,
            config.feature_dim,
        )?;
        let fc2 = linear(&(path / "fc2"), config.feature_dim, config.feature_dim)?;
        let (recurrent, regressor_in) = if config.lstm_layers == 0 {
            (None, config.feature_dim)
        } else {
            let init_pose = linear(&(path / "init_pose"), config.feature_dim, POSE_DOF)?;
            let lstm_config = LstmConfig {
                input_size: config.feature_dim + POSE_DOF,
                hidden_size: config.lstm_hidden,
                num_layers: config.lstm_layers,
                bidirectional: true,
                dropout: 0.0,
            };
            let lstm = BiLstm::new(&(path / "lstm"), &lstm_config)?;
            (Some((init_pose, lstm)), 2 * config.lstm_hidden)
        };
        let mut regressor = linear(&(path / "regressor"), regressor_in, POSE_DOF)?;
        if let Some(p0) = config.initial_pose {
            if !(config.pose_scale.is_finite() && config.pose_scale != 0.0)
                || config
                    .rotation_scale
                    .is_some_and(|r| !(r.is_finite() && r != 0.0))
                || p0.iter().any(|v| !v.is_finite())
            {
                return Err(NetsError::Config {
                    field: "initial_pose",
                    reason: format!(
                        "{p0:?} needs finite values and finite, non-zero pose_scale and \
                         rotation_scale (got {}, {:?})",
                        config.pose_scale, config.rotation_scale
                    ),
                });
            }
            let scales = dof_scales(config);
            let bias: Vec<f32> = p0.iter().zip(scales).map(|(v, s)| (v / s) as f32).collect();
            let bias = Tensor::from_slice(&bias).to_device(regressor.bias.device());
            tch::no_grad(|| -> Result<()> {
                let _zeroed = regressor.weight.f_zero_()?;
                regressor.bias.f_copy_(&bias)?;
                Ok(())
            })?;
        }
        let mask_decoder = if config.predict_masks {
            let dc = config.mask_decoder.with_out_channels(1);
            Some(Decoder::new(&(path / "mask_decoder"), ch, &dc)?)
        } else {
            None
        };
        Ok(PoseNet {
            encoder,
            fc1,
            fc2,
            recurrent,
            regressor,
            mask_decoder,
            scales: gated_scales(config, 1.0, path.device())?,
            rotation_gate: 1.0,
            config: config.clone(),
        })
    }

    /// Sets the gate `g` in [0, 1] on the rotation outputs: `p = [g r_s w, pose_scale t]` of the
    /// regressor's `[w, t]` (and the same on the initial-pose head). With `g = 0` the rotation is
    /// exactly 0 and no gradient reaches the rotation rows of the last layers, so Adam leaves them
    /// where they are (zero weights and a zero bias with an `initial_pose` whose rotation is 0):
    /// a rotation warm-up lets depth and translation explain the first steps alone. A network is
    /// built with `g = 1`; the gate is not a parameter and is not saved.
    pub fn set_rotation_gate(&mut self, gate: f64) -> Result<()> {
        if !(0.0..=1.0).contains(&gate) {
            return Err(NetsError::Config {
                field: "rotation_gate",
                reason: format!("{gate} not in [0, 1]"),
            });
        }
        if gate == self.rotation_gate {
            return Ok(());
        }
        self.scales = gated_scales(&self.config, gate, self.scales.device())?;
        self.rotation_gate = gate;
        Ok(())
    }

    /// The gate on the rotation outputs ([`PoseNet::set_rotation_gate`]).
    pub fn rotation_gate(&self) -> f64 {
        self.rotation_gate
    }

    /// The configuration it was built with.
    pub fn config(&self) -> &PoseNetConfig {
        &self.config
    }

    /// Poses and masks of `snippet` (B, L, 3, H, W), L >= 2, H and W multiples of 32.
    /// A network built with `depth_features` needs [`PoseNet::forward_with`] instead.
    pub fn forward_t(&self, snippet: &Tensor, train: bool) -> Result<PoseOutput> {
        self.forward_with(snippet, None, train, true)
    }

    /// Poses only (the test-time path: the mask decoder is skipped, `masks` is empty).
    pub fn poses_t(&self, snippet: &Tensor, train: bool) -> Result<PoseOutput> {
        self.forward_with(snippet, None, train, false)
    }

    /// [`PoseNet::forward_t`] with the frames' depth maps `depth` (B, L, 1, H', W'), any unit,
    /// H' and W' at least [`DEPTH_CELLS`]; `Some` exactly when the network was built with
    /// `depth_features` (else a [`NetsError::Config`] error). `with_masks = false` is
    /// [`PoseNet::poses_t`]'s path.
    pub fn forward_with(
        &self,
        snippet: &Tensor,
        depth: Option<&Tensor>,
        train: bool,
        with_masks: bool,
    ) -> Result<PoseOutput> {
        if depth.is_some() != self.config.depth_features {
            return Err(NetsError::Config {
                field: "depth_features",
                reason: format!(
                    "{} but the pose net was {} a depth map",
                    self.config.depth_features,
                    if depth.is_some() {
                        "given"
                    } else {
                        "not given"
                    }
                ),
            });
        }
        let expected =
            format!("(B, L, 3, H, W) with L >= 2 and H, W multiples of {ENCODER_STRIDE}");
        let size = check_dims(snippet, "snippet", 5, &expected)?;
        let (b, l, h, w) = (size[0], size[1], size[3], size[4]);
        if b < 1
            || l < 2
            || size[2] != 3
            || h % ENCODER_STRIDE != 0
            || w % ENCODER_STRIDE != 0
            || h < 1
            || w < 1
        {
            return Err(NetsError::Shape {
                arg: "snippet",
                expected,
                got: size,
            });
        }
        let n = l - 1;
        let prev = snippet.f_narrow(1, 0, n)?;
        let next = snippet.f_narrow(1, 1, n)?;
        let pairs =
            Tensor::f_cat(&[&prev, &next], 2)?.f_reshape([b * n, 3 * FRAMES_PER_PAIR, h, w])?;
        let features = self.encoder.forward_t(&pairs, train)?;
        let mut pooled = features[NUM_FEATURES - 1]
            .f_adaptive_avg_pool2d([1, 1])?
            .f_flatten(1, -1)?;
        if self.config.flow_features {
            let flow = cell_flow(
                &prev.f_reshape([b * n, 3, h, w])?,
                &next.f_reshape([b * n, 3, h, w])?,
            )?;
            pooled = Tensor::f_cat(&[&pooled, &flow.f_to_kind(pooled.kind())?], 1)?;
        }
        if let Some(depth) = depth {
            let dsize = depth.size();
            if dsize.len() != 5 || dsize[0] != b || dsize[1] != l {
                return Err(NetsError::Shape {
                    arg: "depth",
                    expected: format!("({b}, {l}, 1, H', W'): the snippet's B and L"),
                    got: dsize,
                });
            }
            let cells = depth_cells(depth)?;
            pooled = Tensor::f_cat(&[&pooled, &cells.f_to_kind(pooled.kind())?], 1)?;
        }
        let f = self
            .fc1
            .forward(&pooled)?
            .f_relu()?
            .f_dropout(self.config.dropout, train)?;
        let f = self
            .fc2
            .forward(&f)?
            .f_relu()?
            .f_dropout(self.config.dropout, train)?;
        let Some((init_pose, lstm)) = &self.recurrent else {
            // SfMLearner's pose CNN: each pair's pose from its own features.
            let poses = self
                .regressor
                .forward(&f)?
                .f_mul(&self.scales(&f)?)?
                .f_view([b, n, POSE_DOF])?;
            let masks = self.masks(&features, b, n, with_masks)?;
            return Ok(PoseOutput {
                initial_poses: poses.shallow_clone(),
                poses,
                masks,
            });
        };
        let initial = init_pose
            .forward(&f)?
            .f_mul(&self.scales(&f)?)?
            .f_view([b, n, POSE_DOF])?;
        let zeros = Tensor::f_zeros([b, 1, POSE_DOF], (initial.kind(), initial.device()))?;
        let previous = Tensor::f_cat(&[&zeros, &initial.f_narrow(1, 0, n - 1)?], 1)?;
        let lstm_in = Tensor::f_cat(&[&f.f_view([b, n, self.config.feature_dim])?, &previous], 2)?;
        let hidden = lstm.forward_t(&lstm_in, train)?;
        let poses = self
            .regressor
            .forward(&hidden)?
            .f_mul(&self.scales(&hidden)?)?;
        let masks = self.masks(&features, b, n, with_masks)?;
        Ok(PoseOutput {
            poses,
            initial_poses: initial,
            masks,
        })
    }

    /// The per-DoF output scales (6,) in the kind and on the device of `like`.
    fn scales(&self, like: &Tensor) -> Result<Tensor> {
        Ok(self
            .scales
            .f_to_kind(like.kind())?
            .f_to_device(like.device())?)
    }

    /// The explainability masks of the pairs' encoder features, (B, n, h_s, w_s) per scale; empty
    /// without a mask decoder or when not asked for.
    fn masks(&self, features: &[Tensor], b: i64, n: i64, with_masks: bool) -> Result<Vec<Tensor>> {
        Ok(match self.mask_decoder.as_ref().filter(|_| with_masks) {
            Some(dec) => dec
                .forward(features)?
                .into_iter()
                .map(|m| {
                    let s = m.size();
                    Ok(m.f_view([b, n, s[2], s[3]])?)
                })
                .collect::<Result<Vec<_>>>()?,
            None => Vec::new(),
        })
    }

    /// The pair encoder.
    pub fn encoder(&self) -> &ResNetEncoder {
        &self.encoder
    }
}
