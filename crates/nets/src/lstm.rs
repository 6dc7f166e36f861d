//! A multi-layer (bidirectional) LSTM with PyTorch's `nn.LSTM` parameter names and semantics.

use crate::error::{NetsError, Result};
use crate::layers::{check_dims, torch_default_bound};
use tch::{Tensor, nn};

/// LSTM gates per hidden unit (input, forget, cell, output).
const LSTM_GATES: i64 = 4;

/// Configuration of a [`BiLstm`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LstmConfig {
    /// Features per time step of the input.
    pub input_size: i64,
    /// Hidden units per direction.
    pub hidden_size: i64,
    /// Stacked layers.
    pub num_layers: i64,
    /// Whether a reverse-direction LSTM runs too (outputs concatenated).
    pub bidirectional: bool,
    /// Dropout between layers in training (PyTorch's `dropout`).
    pub dropout: f64,
}

impl Default for LstmConfig {
    /// The paper's: 2 layers, bidirectional, 1000 hidden units, input 512 + 6.
    fn default() -> Self {
        LstmConfig {
            input_size: 518,
            hidden_size: 1000,
            num_layers: 2,
            bidirectional: true,
            dropout: 0.0,
        }
    }
}

/// A batch-first LSTM equal to `torch.nn.LSTM(input_size, hidden_size, num_layers, bidirectional,
/// batch_first=True)`: per layer and direction
/// `i, f, g, o = split(W_ih x_t + b_ih + W_hh h_{t-1} + b_hh)`, `c_t = s(f) c_{t-1} + s(i) tanh(g)`,
/// `h_t = s(o) tanh(c_t)`, zero initial state. Parameters `weight_ih_l{k}[_reverse]`,
/// `weight_hh_l{k}[_reverse]` (4H, in) / (4H, H), `bias_ih_l{k}[_reverse]`, `bias_hh_l{k}[_reverse]` (4H),
/// initialised U(-1/sqrt(H), 1/sqrt(H)) as PyTorch does.
#[derive(Debug)]
pub struct BiLstm {
    flat_weights: Vec<Tensor>,
    config: LstmConfig,
}

impl BiLstm {
    /// Creates the LSTM's variables under `path`.
    pub fn new(path: &nn::Path, config: &LstmConfig) -> Result<Self> {
        for (field, v) in [
            ("input_size", config.input_size),
            ("hidden_size", config.hidden_size),
            ("num_layers", config.num_layers),
        ] {
            if v < 1 {
                return Err(NetsError::Config {
                    field,
                    reason: format!("{v} < 1"),
                });
            }
        }
        if !(0.0..1.0).contains(&config.dropout) {
            return Err(NetsError::Config {
                field: "dropout",
                reason: format!("{} not in [0, 1)", config.dropout),
            });
        }
        let h = config.hidden_size;
        let dirs = if config.bidirectional { 2 } else { 1 };
        let init = torch_default_bound(h);
        let mut flat_weights = Vec::new();
        for layer in 0..config.num_layers {
            let d_in = if layer == 0 {
                config.input_size
            } else {
                h * dirs
            };
            for dir in 0..dirs {
                let sfx = if dir == 1 { "_reverse" } else { "" };
                flat_weights.push(path.f_var(
                    &format!("weight_ih_l{layer}{sfx}"),
                    &[LSTM_GATES * h, d_in],
                    init,
                )?);
                flat_weights.push(path.f_var(
                    &format!("weight_hh_l{layer}{sfx}"),
                    &[LSTM_GATES * h, h],
                    init,
                )?);
                flat_weights.push(path.f_var(
                    &format!("bias_ih_l{layer}{sfx}"),
                    &[LSTM_GATES * h],
                    init,
                )?);
                flat_weights.push(path.f_var(
                    &format!("bias_hh_l{layer}{sfx}"),
                    &[LSTM_GATES * h],
                    init,
                )?);
            }
        }
        Ok(BiLstm {
            flat_weights,
            config: config.clone(),
        })
    }

    /// The configuration it was built with.
    pub fn config(&self) -> &LstmConfig {
        &self.config
    }

    /// Features of the last layer for every step of `xs` (B, T, input_size): (B, T, dirs * hidden_size).
    ///
    /// `train` switches the dropout between layers. Without such dropout (`dropout == 0`) the
    /// recurrence runs in training mode whatever `train` says: the values are the same, and cuDNN's
    /// RNN backward refuses an evaluation-mode forward ("cudnn RNN backward can only be called in
    /// training mode"), which a loss through a pose computed with `train = false` needs (the
    /// trainer's backward pose pass with its batch norm in evaluation mode).
    pub fn forward_t(&self, xs: &Tensor, train: bool) -> Result<Tensor> {
        let expected = format!("(B, T, {})", self.config.input_size);
        let size = check_dims(xs, "xs", 3, &expected)?;
        if size[2] != self.config.input_size || size[0] < 1 || size[1] < 1 {
            return Err(NetsError::Shape {
                arg: "xs",
                expected,
                got: size,
            });
        }
        let dirs = if self.config.bidirectional { 2 } else { 1 };
        let state = Tensor::f_zeros(
            [
                self.config.num_layers * dirs,
                size[0],
                self.config.hidden_size,
            ],
            (xs.kind(), xs.device()),
        )?;
        let (out, _h, _c) = xs.f_lstm(
            &[&state, &state],
            &self.flat_weights.iter().collect::<Vec<_>>(),
            true,
            self.config.num_layers,
            self.config.dropout,
            train || self.config.dropout == 0.0,
            self.config.bidirectional,
            true,
        )?;
        Ok(out)
    }
}
