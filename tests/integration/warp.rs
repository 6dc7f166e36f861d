//! fogvo-warp against an independent PyTorch implementation (through `FOGVO_PYTHON`): the
//! monodepth2-style warp (own Rodrigues, backprojection, projection, `F.grid_sample` with
//! `padding_mode="border"`, `align_corners=True`), its autograd gradients, and SfMLearner's
//! `euler2mat`.

use std::process::Command;

use fogvo_warp::{Intrinsics, reconstruct, se3};
use tch::{Device, Kind, Tensor};

const REFERENCE: &str = r#"
import sys, torch
import torch.nn.functional as F
from safetensors.torch import load_file, save_file

x = load_file(sys.argv[1])
src, depth, pose, K, tgt = x["src"], x["depth"], x["pose"].clone(), x["k"], x["tgt"]
depth = depth.clone()
pose.requires_grad_(True)
depth.requires_grad_(True)
B, C, H, W = src.shape

def rodrigues(w):
    theta = w.norm(dim=1, keepdim=True).clamp_min(1e-12)
    a = (w / theta)
    ax, ay, az = a[:, 0], a[:, 1], a[:, 2]
    c, s = torch.cos(theta[:, 0]), torch.sin(theta[:, 0])
    C1 = 1 - c
    R = torch.stack([
        c + ax * ax * C1, ax * ay * C1 - az * s, ax * az * C1 + ay * s,
        ay * ax * C1 + az * s, c + ay * ay * C1, ay * az * C1 - ax * s,
        az * ax * C1 - ay * s, az * ay * C1 + ax * s, c + az * az * C1], 1).view(-1, 3, 3)
    return R

R = rodrigues(pose[:, :3])
t = pose[:, 3:].unsqueeze(2)
v, u = torch.meshgrid(torch.arange(H, dtype=src.dtype), torch.arange(W, dtype=src.dtype), indexing="ij")
pix = torch.stack([u.reshape(-1), v.reshape(-1), torch.ones(H * W, dtype=src.dtype)], 0)
cam = torch.linalg.inv(K) @ pix * depth.view(B, 1, -1)
p = R @ cam + t
z = p[:, 2:3]
q = (K @ p)[:, :2] / z.clamp_min(1e-3)
gx = q[:, 0] / (W - 1) * 2 - 1
gy = q[:, 1] / (H - 1) * 2 - 1
grid = torch.stack([gx, gy], -1).view(B, H, W, 2)
warped = F.grid_sample(src, grid, mode="bilinear", padding_mode="border", align_corners=True)
loss = ((warped - tgt) ** 2).mean()
loss.backward()

def euler2mat(z, y, x):
    o, n = torch.ones_like(z), torch.zeros_like(z)
    zm = torch.stack([z.cos(), -z.sin(), n, z.sin(), z.cos(), n, n, n, o], 1).view(-1, 3, 3)
    ym = torch.stack([y.cos(), n, y.sin(), n, o, n, -y.sin(), n, y.cos()], 1).view(-1, 3, 3)
    xm = torch.stack([o, n, n, n, x.cos(), -x.sin(), n, x.sin(), x.cos()], 1).view(-1, 3, 3)
    return xm @ ym @ zm

e = x["euler"]
save_file({
    "warped": warped.detach().contiguous(),
    "pose_grad": pose.grad.contiguous(),
    "depth_grad": depth.grad.contiguous(),
    "euler": euler2mat(e[:, 0], e[:, 1], e[:, 2]).contiguous(),
}, sys.argv[2])
"#;

fn python() -> String {
    std::env::var("FOGVO_PYTHON")
        .ok()
        .or_else(|| option_env!("FOGVO_PYTHON").map(String::from))
        .expect("FOGVO_PYTHON must point at the project's Python (set by .cargo/config.toml; run `make setup`)")
}

fn max_abs(a: &Tensor, b: &Tensor) -> f64 {
    f64::try_from((a - b).abs().max()).unwrap()
}

#[test]
fn warp_matches_pytorch_reference() {
    let (b, h, w) = (2, 20, 28);
    let opts = (Kind::Double, Device::Cpu);
    let u = Tensor::arange(w, opts).view([1, 1, 1, w]);
    let v = Tensor::arange(h, opts).view([1, 1, h, 1]);
    let c = Tensor::from_slice(&[0.0, 1.0, 2.0]).view([1, 3, 1, 1]);
    let src = ((&u * 0.35 + &v * 0.2 + &c).sin() * 0.4 + 0.5).repeat([b, 1, 1, 1]);
    let tgt = ((&u * 0.3 - &v * 0.25 + &c * 2.0).cos() * 0.4 + 0.5).repeat([b, 1, 1, 1]);
    let depth = (Tensor::rand([b, 1, h, w], opts) * 20.0 + 2.0).set_requires_grad(true);
    let pose = Tensor::from_slice(&[
        0.02, -0.03, 0.01, 0.2, -0.1, 0.5, -0.04, 0.05, 0.02, -0.3, 0.05, -0.4,
    ])
    .view([b, 6])
    .set_requires_grad(true);
    let k = Intrinsics::new(30.0, 28.0, 13.5, 9.5);
    let k_t = Tensor::from_slice(&[k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0])
        .view([1, 3, 3])
        .repeat([b, 1, 1]);
    let euler = Tensor::from_slice(&[0.3, -0.2, 0.5, -1.0, 0.7, 2.0]).view([b, 3]);

    let t = se3::pose_vec_to_matrix(&pose).unwrap();
    let rec = reconstruct(&src, &depth, &t, &k_t).unwrap();
    (&rec.warped - &tgt).square().mean(Kind::Double).backward();

    let dir = tempfile::tempdir().unwrap();
    let (inp, out) = (
        dir.path().join("in.safetensors"),
        dir.path().join("out.safetensors"),
    );
    Tensor::write_safetensors(
        &[
            ("src", &src),
            ("tgt", &tgt),
            ("depth", &depth.detach()),
            ("pose", &pose.detach()),
            ("k", &k_t),
            ("euler", &euler),
        ],
        &inp,
    )
    .unwrap();
    let status = Command::new(python())
        .args(["-c", REFERENCE])
        .arg(&inp)
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success(), "reference script failed: {status}");
    let r: std::collections::HashMap<String, Tensor> = Tensor::read_safetensors(&out)
        .unwrap()
        .into_iter()
        .collect();

    let d_warp = max_abs(&rec.warped, &r["warped"]);
    assert!(d_warp < 1e-10, "warped differs by {d_warp}");
    let d_pose = max_abs(&pose.grad(), &r["pose_grad"]);
    assert!(d_pose < 1e-9, "pose gradient differs by {d_pose}");
    let d_depth = max_abs(&depth.grad(), &r["depth_grad"]);
    assert!(d_depth < 1e-10, "depth gradient differs by {d_depth}");
    assert!(
        f64::try_from(pose.grad().abs().max()).unwrap() > 1e-4,
        "vanishing gradient"
    );
    let e = se3::euler_zyx_to_matrix(&euler).unwrap();
    assert!(max_abs(&e, &r["euler"]) < 1e-12);
}
