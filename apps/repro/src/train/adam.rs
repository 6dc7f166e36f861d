//! Adam written over named tensors, so that its state (m, v, step) can be saved and resumed exactly.
//!
//! tch's `nn::Optimizer` wraps libtorch's C++ optimiser whose moment buffers cannot be exported, which
//! would make `--resume` inexact. This is the textbook algorithm (Kingma & Ba, Algorithm 1) with
//! PyTorch's defaults and bias correction:
//!
//! `g += wd * p;  m = b1 m + (1 - b1) g;  v = b2 v + (1 - b2) g^2;`
//! `p -= lr * (m / (1 - b1^t)) / (sqrt(v / (1 - b2^t)) + eps)`
//!
//! which is what `torch.optim.Adam` computes (L2 weight decay, not AdamW).

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use tch::Tensor;

/// Hyper-parameters of one Adam optimiser.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AdamParams {
    /// Learning rate.
    pub lr: f64,
    /// First-moment decay.
    pub beta1: f64,
    /// Second-moment decay.
    pub beta2: f64,
    /// Denominator epsilon.
    pub eps: f64,
    /// L2 weight decay added to the gradient.
    pub weight_decay: f64,
    /// Global gradient-norm clip (0 = none).
    pub grad_clip: f64,
}

/// Adam over a fixed set of named trainable tensors.
pub struct Adam {
    params: AdamParams,
    vars: Vec<(String, Tensor)>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    /// Each variable's factor on the learning rate (1 unless [`Adam::set_factor`] changed it; a
    /// schedule, not saved).
    factor: Vec<f64>,
    step: u64,
}

/// The JSON part of an Adam checkpoint (the moments go to a safetensors file beside it).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct AdamState {
    /// Hyper-parameters in force.
    pub params: AdamParams,
    /// Number of steps taken (the `t` of the bias correction).
    pub step: u64,
    /// Variable names, in order, for a consistency check on load.
    pub names: Vec<String>,
}

impl Adam {
    /// Creates the optimiser over `vars` (name, tensor with `requires_grad`). Names must be unique.
    pub fn new(params: AdamParams, vars: Vec<(String, Tensor)>) -> Result<Self> {
        let mut seen = std::collections::BTreeSet::new();
        for (name, t) in &vars {
            if !seen.insert(name.clone()) {
                bail!("Adam: duplicate variable name {name}");
            }
            if !t.requires_grad() {
                bail!("Adam: variable {name} does not require grad");
            }
        }
        let m = vars.iter().map(|(_, t)| t.zeros_like()).collect();
        let v = vars.iter().map(|(_, t)| t.zeros_like()).collect();
        let factor = vec![1.0; vars.len()];
        Ok(Self {
            params,
            vars,
            m,
            v,
            factor,
            step: 0,
        })
    }

    /// Builds the variable list of several var stores, names prefixed by the store's label.
    pub fn collect(stores: &[(&str, &tch::nn::VarStore)]) -> Vec<(String, Tensor)> {
        let mut out = Vec::new();
        for (label, vs) in stores {
            let vars: BTreeMap<String, Tensor> = vs.variables().into_iter().collect();
            for (name, t) in vars {
                if t.requires_grad() {
                    out.push((format!("{label}/{name}"), t));
                }
            }
        }
        out
    }

    /// Number of steps taken.
    #[cfg(test)]
    pub fn step_count(&self) -> u64 {
        self.step
    }

    /// Sets the learning rate of the following steps (a schedule; the checkpoint keeps the base rate).
    pub fn set_lr(&mut self, lr: f64) {
        self.params.lr = lr;
    }

    /// Sets the factor on the learning rate of the variables of the store labelled `label` (names
    /// `label/...`, as [`Adam::collect`] gives them): they step by `factor * lr` from now on.
    pub fn set_factor(&mut self, label: &str, factor: f64) {
        let prefix = format!("{label}/");
        for ((name, _), f) in self.vars.iter().zip(self.factor.iter_mut()) {
            if name.starts_with(&prefix) {
                *f = factor;
            }
        }
    }

    /// Sets every gradient to zero.
    pub fn zero_grad(&mut self) {
        for (_, t) in self.vars.iter_mut() {
            t.zero_grad();
        }
    }

    /// Global L2 norm of the current gradients (variables without a gradient count as 0):
    /// `sqrt(sum_v sum(g_v^2))`, summed in f64 on the variables' device and read once (one device
    /// synchronisation per call, not one per variable: hundreds per step on a GPU).
    pub fn grad_norm(&self) -> f64 {
        tch::no_grad(|| {
            let sums: Vec<Tensor> = self
                .vars
                .iter()
                .map(|(_, t)| t.grad())
                .filter(|g| g.defined())
                .map(|g| g.square().sum(tch::Kind::Double))
                .collect();
            if sums.is_empty() {
                return 0.0;
            }
            Tensor::stack(&sums, 0)
                .sum(tch::Kind::Double)
                .double_value(&[])
                .sqrt()
        })
    }

    /// One Adam update with the current gradients. Variables with no gradient are left unchanged
    /// (as in PyTorch, their moments are not updated either).
    pub fn step(&mut self) {
        let p = self.params;
        self.step += 1;
        let t = self.step as f64;
        let bc1 = 1.0 - p.beta1.powf(t);
        let bc2 = 1.0 - p.beta2.powf(t);
        let clip_scale = if p.grad_clip > 0.0 {
            let norm = self.grad_norm();
            if norm > p.grad_clip {
                p.grad_clip / (norm + 1e-6)
            } else {
                1.0
            }
        } else {
            1.0
        };
        tch::no_grad(|| {
            for (i, (_, var)) in self.vars.iter_mut().enumerate() {
                let grad = var.grad();
                if !grad.defined() {
                    continue;
                }
                let mut g = if clip_scale != 1.0 {
                    &grad * clip_scale
                } else {
                    grad.shallow_clone()
                };
                if p.weight_decay != 0.0 {
                    g += &*var * p.weight_decay;
                }
                let m = &mut self.m[i];
                let _ = m.g_mul_scalar_(p.beta1);
                let _ = m.g_add_(&(&g * (1.0 - p.beta1)));
                let v = &mut self.v[i];
                let _ = v.g_mul_scalar_(p.beta2);
                let _ = v.g_add_(&(g.square() * (1.0 - p.beta2)));
                let denom = (&*v / bc2).sqrt() + p.eps;
                let update = (&*m / bc1) / denom * (p.lr * self.factor[i]);
                let _ = var.g_sub_(&update);
            }
        });
    }

    /// Saves the moments to `moments` (safetensors) and returns the JSON state.
    pub fn save(&self, moments: &Path) -> Result<AdamState> {
        let mut named: Vec<(String, &Tensor)> = Vec::with_capacity(2 * self.vars.len());
        for (i, (name, _)) in self.vars.iter().enumerate() {
            named.push((format!("m/{name}"), &self.m[i]));
            named.push((format!("v/{name}"), &self.v[i]));
        }
        Tensor::write_safetensors(&named, moments)
            .with_context(|| format!("writing optimiser moments {}", moments.display()))?;
        Ok(AdamState {
            params: self.params,
            step: self.step,
            names: self.vars.iter().map(|(n, _)| n.clone()).collect(),
        })
    }

    /// Restores the moments and step written by [`Adam::save`].
    pub fn load(&mut self, state: &AdamState, moments: &Path) -> Result<()> {
        let names: Vec<String> = self.vars.iter().map(|(n, _)| n.clone()).collect();
        if names != state.names {
            bail!(
                "optimiser state {} was saved for a different set of variables ({} vs {} names)",
                moments.display(),
                state.names.len(),
                names.len()
            );
        }
        let tensors: BTreeMap<String, Tensor> = Tensor::read_safetensors(moments)
            .with_context(|| format!("reading optimiser moments {}", moments.display()))?
            .into_iter()
            .collect();
        for (i, name) in names.iter().enumerate() {
            for (prefix, slot) in [("m", &mut self.m[i]), ("v", &mut self.v[i])] {
                let key = format!("{prefix}/{name}");
                let src = tensors
                    .get(&key)
                    .with_context(|| format!("{} lacks {key}", moments.display()))?;
                if src.size() != slot.size() {
                    bail!(
                        "{}: {key} has shape {:?}, expected {:?}",
                        moments.display(),
                        src.size(),
                        slot.size()
                    );
                }
                tch::no_grad(|| slot.copy_(&src.to_device(slot.device())));
            }
        }
        self.step = state.step;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind};

    fn params() -> AdamParams {
        AdamParams {
            lr: 0.1,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.0,
            grad_clip: 0.0,
        }
    }

    /// A store's factor scales its variables' steps alone: Adam's first step is `lr sign(g)`, so
    /// `pose/x` moves by 0.1 x 0.1 and `depth/y` by 0.1; a factor of 1 restores the full step.
    #[test]
    fn a_stores_factor_scales_only_its_own_steps() {
        let x = Tensor::from_slice(&[1.0f32, -1.0]).set_requires_grad(true);
        let y = Tensor::from_slice(&[1.0f32, -1.0]).set_requires_grad(true);
        let vars = vec![
            ("pose/x".to_string(), x.shallow_clone()),
            ("depth/y".to_string(), y.shallow_clone()),
        ];
        let mut opt = Adam::new(params(), vars).unwrap();
        opt.set_factor("pose", 0.1);
        opt.zero_grad();
        (x.square().sum(Kind::Float) + y.square().sum(Kind::Float)).backward();
        opt.step();
        let moved = |t: &Tensor| (t.double_value(&[0]), t.double_value(&[1]));
        let (x0, x1) = moved(&x);
        let (y0, y1) = moved(&y);
        assert!(
            (x0 - 0.99).abs() < 1e-6 && (x1 + 0.99).abs() < 1e-6,
            "{x0} {x1}"
        );
        assert!(
            (y0 - 0.9).abs() < 1e-6 && (y1 + 0.9).abs() < 1e-6,
            "{y0} {y1}"
        );
        // The label is a whole path segment: "pos" names no store.
        opt.set_factor("pos", 0.0);
        assert!(opt.factor.iter().all(|&f| f > 0.0));
        opt.set_factor("pose", 1.0);
        assert_eq!(opt.factor, vec![1.0, 1.0]);
    }

    /// Against the closed form of the first steps on f(x) = sum(x^2) (grad 2x), computed here in f64.
    #[test]
    fn matches_reference_adam_on_a_quadratic() {
        let x = Tensor::from_slice(&[1.0f32, -2.0, 0.5]).set_requires_grad(true);
        let mut opt = Adam::new(params(), vec![("x".into(), x.shallow_clone())]).unwrap();
        let mut reference = [1.0f64, -2.0, 0.5];
        let (mut m, mut v) = ([0.0f64; 3], [0.0f64; 3]);
        for step in 1..=5 {
            opt.zero_grad();
            x.square().sum(Kind::Float).backward();
            opt.step();
            for i in 0..3 {
                let g = 2.0 * reference[i];
                m[i] = 0.9 * m[i] + 0.1 * g;
                v[i] = 0.999 * v[i] + 0.001 * g * g;
                let mh = m[i] / (1.0 - 0.9f64.powi(step));
                let vh = v[i] / (1.0 - 0.999f64.powi(step));
                reference[i] -= 0.1 * mh / (vh.sqrt() + 1e-8);
            }
        }
        let got: Vec<f32> = Vec::<f32>::try_from(&x.detach()).unwrap();
        for i in 0..3 {
            assert!(
                (got[i] as f64 - reference[i]).abs() < 1e-5,
                "{i}: {} vs {}",
                got[i],
                reference[i]
            );
        }
    }

    #[test]
    fn save_load_resumes_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let run = |resume_at: Option<usize>| -> Vec<f32> {
            let x = Tensor::from_slice(&[0.3f32, -1.2]).set_requires_grad(true);
            let mut opt = Adam::new(params(), vec![("x".into(), x.shallow_clone())]).unwrap();
            for step in 0..6 {
                if Some(step) == resume_at {
                    let path = dir.path().join("m.safetensors");
                    let state = opt.save(&path).unwrap();
                    let snapshot = x.detach().copy();
                    let x2 = snapshot.set_requires_grad(true);
                    let mut opt2 =
                        Adam::new(params(), vec![("x".into(), x2.shallow_clone())]).unwrap();
                    opt2.load(&state, &path).unwrap();
                    for _ in step..6 {
                        opt2.zero_grad();
                        (x2.pow_tensor_scalar(4)).sum(Kind::Float).backward();
                        opt2.step();
                    }
                    return Vec::<f32>::try_from(&x2.detach()).unwrap();
                }
                opt.zero_grad();
                (x.pow_tensor_scalar(4)).sum(Kind::Float).backward();
                opt.step();
            }
            Vec::<f32>::try_from(&x.detach()).unwrap()
        };
        let straight = run(None);
        let resumed = run(Some(3));
        assert_eq!(straight, resumed);
        let _ = Device::Cpu;
    }

    #[test]
    fn load_rejects_other_variables() {
        let dir = tempfile::tempdir().unwrap();
        let a = Tensor::zeros([2], (Kind::Float, Device::Cpu)).set_requires_grad(true);
        let opt = Adam::new(params(), vec![("a".into(), a)]).unwrap();
        let path = dir.path().join("m.safetensors");
        let state = opt.save(&path).unwrap();
        let b = Tensor::zeros([2], (Kind::Float, Device::Cpu)).set_requires_grad(true);
        let mut other = Adam::new(params(), vec![("b".into(), b)]).unwrap();
        assert!(other.load(&state, &path).is_err());
    }
}
