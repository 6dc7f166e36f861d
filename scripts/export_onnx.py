"""Export a trained fogvo run's depth and pose networks to ONNX, and check them with ONNX Runtime.

`repro export --run R --out DIR` writes DIR/model.json (the sidecar: architecture, input size,
normalisation, depth mapping, pose and intrinsics conventions, the run's weight files) and
DIR/reference.safetensors (a probe input and repro's own outputs on it), then runs this script with the
project's Python:

    python scripts/export_onnx.py --spec DIR/model.json [--no-verify] [--tolerance 1e-4]

It builds a PyTorch mirror of fogvo-nets' `ResNetEncoder`, monodepth2 `Decoder`, `DepthNet` /
`MultiTaskDepthNet` and `PoseNet`, with the same parameter names as the Rust `VarStore`s, loads the
run's safetensors by name (every tensor of the file must be used and every parameter set), exports
DIR/depth.onnx and DIR/pose.onnx with `torch.onnx.export`, then runs both in ONNX Runtime on the
reference inputs and compares with repro's outputs. It prints one JSON object (the differences) on stdout
and exits 1 when a difference exceeds the tolerance.

What the exported graphs compute (the test-time path of `repro infer`):
- depth.onnx: `image` (B, 3, H, W) RGB in [0, 1] -> `disparity` (B, 1, H, W), the sigmoid output of
  scale 0, and `depth` (B, 1, H, W) = 1 / (1/max_depth + (1/min_depth - 1/max_depth) disparity) in
  metres, known only up to scale (a monocular net: median-scale it as the KITTI evaluation does).
  The transmission decoder of the multi-task module is not exported (repro does not run it at test time).
- pose.onnx: `snippet` (B, L, 3, H, W) RGB in [0, 1], L = the sidecar's `pose.snippet_length` (fixed
  at export: the BiLSTM is unrolled over L steps) -> `poses` (B, L-1, 6), `[wx, wy, wz, tx, ty, tz]`
  (axis-angle in radians, translation up to scale) of each consecutive pair, T = [[R(w), t], [0, 1]]
  mapping points of frame i into frame i+1. The explainability masks are not exported. With the
  sidecar's `flow_features` the graph also computes fogvo_nets::cell_flow (parameter-free coarse
  Lucas-Kanade flow, its cell means as matrix products), and `rotation_scale` (when set) scales the
  rotation outputs instead of `pose_scale`.
"""

import argparse
import contextlib
import json
import sys
import warnings
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

POSE_DOF = 6
NUM_FEATURES = 5
NUM_SCALES = 4
IMAGENET_MEAN = [0.485, 0.456, 0.406]
IMAGENET_STD = [0.229, 0.224, 0.225]
BN_EPS = 1e-5
ONNX_OPSET = 18
# fogvo_nets::motion (the pose net's optional Lucas-Kanade flow features): same constants.
FLOW_LEVELS = 3
FLOW_CELLS = (4, 12)
FLOW_UNIT = 2.0
FLOW_CLAMP = 4.0
FLOW_EPS_REL = 1e-2
FLOW_EPS_ABS = 1e-7
FLOW_FEATURES = FLOW_LEVELS * 2 * FLOW_CELLS[0] * FLOW_CELLS[1]


def fail(message):
    """Prints `export_onnx.py: error: message` on stderr and exits 2 (bad input, not a mismatch)."""
    print(f"export_onnx.py: error: {message}", file=sys.stderr)
    sys.exit(2)


class BasicBlock(nn.Module):
    """torchvision's BasicBlock: conv3x3(stride), bn, relu, conv3x3, bn, + shortcut, relu."""

    def __init__(self, c_in, planes, stride):
        super().__init__()
        self.conv1 = nn.Conv2d(c_in, planes, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(planes, eps=BN_EPS)
        self.conv2 = nn.Conv2d(planes, planes, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(planes, eps=BN_EPS)
        self.downsample = None
        if stride != 1 or c_in != planes:
            self.downsample = nn.Sequential(
                nn.Conv2d(c_in, planes, 1, stride, 0, bias=False),
                nn.BatchNorm2d(planes, eps=BN_EPS),
            )

    def forward(self, x):
        y = F.relu(self.bn1(self.conv1(x)))
        y = self.bn2(self.conv2(y))
        s = x if self.downsample is None else self.downsample(x)
        return F.relu(y + s)


class Bottleneck(nn.Module):
    """torchvision's Bottleneck (stride on the 3x3): 1x1, 3x3, 1x1 x4, + shortcut, relu."""

    def __init__(self, c_in, planes, stride):
        super().__init__()
        c_out = 4 * planes
        self.conv1 = nn.Conv2d(c_in, planes, 1, 1, 0, bias=False)
        self.bn1 = nn.BatchNorm2d(planes, eps=BN_EPS)
        self.conv2 = nn.Conv2d(planes, planes, 3, stride, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(planes, eps=BN_EPS)
        self.conv3 = nn.Conv2d(planes, c_out, 1, 1, 0, bias=False)
        self.bn3 = nn.BatchNorm2d(c_out, eps=BN_EPS)
        self.downsample = None
        if stride != 1 or c_in != c_out:
            self.downsample = nn.Sequential(
                nn.Conv2d(c_in, c_out, 1, stride, 0, bias=False),
                nn.BatchNorm2d(c_out, eps=BN_EPS),
            )

    def forward(self, x):
        y = F.relu(self.bn1(self.conv1(x)))
        y = F.relu(self.bn2(self.conv2(y)))
        y = self.bn3(self.conv3(y))
        s = x if self.downsample is None else self.downsample(x)
        return F.relu(y + s)


class ResNetEncoder(nn.Module):
    """fogvo_nets::ResNetEncoder: ImageNet normalisation inside, five feature maps out."""

    BLOCKS = {18: ([2, 2, 2, 2], False), 34: ([3, 4, 6, 3], False), 50: ([3, 4, 6, 3], True)}

    def __init__(self, layers, in_frames, base_width):
        super().__init__()
        if layers not in self.BLOCKS:
            fail(f"encoder layers {layers} is not one of 18, 34, 50")
        blocks, bottleneck = self.BLOCKS[layers]
        w = base_width
        e = 4 if bottleneck else 1
        self.channels = [w, w * e, 2 * w * e, 4 * w * e, 8 * w * e]
        self.conv1 = nn.Conv2d(3 * in_frames, w, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(w, eps=BN_EPS)
        block = Bottleneck if bottleneck else BasicBlock
        c_in = w
        for s, n in enumerate(blocks):
            stage = []
            for b in range(n):
                stride = 2 if (s > 0 and b == 0) else 1
                stage.append(block(c_in, w << s, stride))
                c_in = self.channels[s + 1]
            setattr(self, f"layer{s + 1}", nn.Sequential(*stage))
        mean = torch.tensor(IMAGENET_MEAN * in_frames).view(1, -1, 1, 1)
        std = torch.tensor(IMAGENET_STD * in_frames).view(1, -1, 1, 1)
        # Not parameters of the Rust VarStore either: constants of the graph.
        self.register_buffer("mean", mean, persistent=False)
        self.register_buffer("std", std, persistent=False)

    def forward(self, images):
        x = (images - self.mean) / self.std
        f0 = F.relu(self.bn1(self.conv1(x)))
        y = F.max_pool2d(f0, 3, 2, 1)
        feats = [f0]
        for s in range(4):
            y = getattr(self, f"layer{s + 1}")(y)
            feats.append(y)
        return feats


class ReflectConv(nn.Module):
    """fogvo-nets' reflection-padded 3x3 convolution (monodepth2's Conv3x3); parameters `weight`, `bias`."""

    def __init__(self, c_in, c_out):
        super().__init__()
        self.weight = nn.Parameter(torch.zeros(c_out, c_in, 3, 3))
        self.bias = nn.Parameter(torch.zeros(c_out))

    def forward(self, x):
        return F.conv2d(F.pad(x, (1, 1, 1, 1), mode="reflect"), self.weight, self.bias)


class ConvBlock(nn.Module):
    """monodepth2's ConvBlock: ELU(ReflectConv(x)), its convolution at `conv`."""

    def __init__(self, c_in, c_out):
        super().__init__()
        self.conv = ReflectConv(c_in, c_out)

    def forward(self, x):
        return F.elu(self.conv(x))


def upsample_aligned_x2(x):
    """fogvo_nets::upsample_aligned_x2: bilinear, align_corners, to (2H-1, 2W-1), last row/column repeated."""
    h, w = x.shape[2], x.shape[3]
    y = F.interpolate(x, size=(2 * h - 1, 2 * w - 1), mode="bilinear", align_corners=True)
    return F.pad(y, (0, 1, 0, 1), mode="replicate")


class Decoder(nn.Module):
    """fogvo_nets::Decoder: monodepth2's decoder with sigmoid heads at scales 0..3."""

    def __init__(self, enc_channels, channels, out_channels, use_skips, upsample):
        super().__init__()
        if upsample not in ("nearest", "aligned"):
            fail(f"decoder upsample {upsample!r} is not nearest or aligned")
        self.use_skips = use_skips
        self.upsample = upsample
        for i in reversed(range(NUM_FEATURES)):
            c_in = enc_channels[-1] if i == NUM_FEATURES - 1 else channels[i + 1]
            setattr(self, f"upconv_{i}_0", ConvBlock(c_in, channels[i]))
            skip = enc_channels[i - 1] if (use_skips and i > 0) else 0
            setattr(self, f"upconv_{i}_1", ConvBlock(channels[i] + skip, channels[i]))
        for s in range(NUM_SCALES):
            setattr(self, f"head_{s}", ReflectConv(channels[s], out_channels))

    def forward(self, feats, scales=NUM_SCALES):
        """Sigmoid outputs of scales 0..scales-1 (scale 0 first)."""
        outputs = [None] * NUM_SCALES
        x = feats[-1]
        for i in reversed(range(NUM_FEATURES)):
            x = getattr(self, f"upconv_{i}_0")(x)
            if self.upsample == "nearest":
                x = F.interpolate(x, scale_factor=2, mode="nearest")
            else:
                x = upsample_aligned_x2(x)
            if self.use_skips and i > 0:
                x = torch.cat([x, feats[i - 1]], 1)
            x = getattr(self, f"upconv_{i}_1")(x)
            if i < scales:
                outputs[i] = torch.sigmoid(getattr(self, f"head_{i}")(x))
        return outputs[:scales]


class DepthExport(nn.Module):
    """DepthNet (`decoder`) or MultiTaskDepthNet (`depth_decoder` + `transmission_decoder`): image -> disparity, depth."""

    def __init__(self, spec):
        super().__init__()
        enc, dec = spec["encoder"], spec["decoder"]
        self.encoder = ResNetEncoder(enc["layers"], 1, enc["base_width"])
        args = (self.encoder.channels, dec["channels"], 1, dec["use_skips"], dec["upsample"])
        self.multitask = spec["multitask"]
        if self.multitask:
            self.depth_decoder = Decoder(*args)
            self.transmission_decoder = Decoder(*args)
        else:
            self.decoder = Decoder(*args)
        self.min_depth = float(spec["min_depth"])
        self.max_depth = float(spec["max_depth"])

    def forward(self, image):
        feats = self.encoder(image)
        dec = self.depth_decoder if self.multitask else self.decoder
        disp = dec(feats, scales=1)[0]
        lo, hi = 1.0 / self.max_depth, 1.0 / self.min_depth
        depth = 1.0 / (lo + (hi - lo) * disp)
        return disp, depth


def cell_means(n, cells):
    """(cells, n): row i averages the bin [floor(i n / cells), ceil((i + 1) n / cells)), as
    adaptive_avg_pool2d does; a matrix product instead of the pooling, which the ONNX exporter
    does not take when n is not a multiple of cells."""
    m = torch.zeros(cells, n)
    for i in range(cells):
        lo, hi = (i * n) // cells, -((-(i + 1) * n) // cells)
        m[i, lo:hi] = 1.0 / (hi - lo)
    return m


def level_flow(g0, g1):
    """Lucas-Kanade flow per cell of grey (N, 1, h, w) images: (N, 2, rows, cols), as
    fogvo_nets::motion::level_flow (central differences of the mean image, I_t = g1 - g0)."""
    h, w = g0.shape[-2:]
    mean = (g0 + g1) * 0.5
    ix = (mean[:, :, 1 : h - 1, 2:] - mean[:, :, 1 : h - 1, : w - 2]) * 0.5
    iy = (mean[:, :, 2:, 1 : w - 1] - mean[:, :, : h - 2, 1 : w - 1]) * 0.5
    it = g1[:, :, 1 : h - 1, 1 : w - 1] - g0[:, :, 1 : h - 1, 1 : w - 1]
    rows = cell_means(h - 2, FLOW_CELLS[0]).to(g0.dtype)
    cols = cell_means(w - 2, FLOW_CELLS[1]).to(g0.dtype).t()

    def cells(t):
        return torch.matmul(torch.matmul(rows, t), cols)

    sxx, syy, sxy = cells(ix * ix), cells(iy * iy), cells(ix * iy)
    bx, by = -cells(ix * it), -cells(iy * it)
    eps = (sxx + syy) * (FLOW_EPS_REL * 0.5) + FLOW_EPS_ABS
    a, d = sxx + eps, syy + eps
    det = a * d - sxy * sxy
    return torch.cat([(d * bx - sxy * by) / det, (a * by - sxy * bx) / det], 1)


def cell_flow(prev, nxt):
    """fogvo_nets::cell_flow: (N, FLOW_FEATURES) features of frame pairs (N, 3, H, W)."""
    g0, g1 = prev.mean(1, keepdim=True), nxt.mean(1, keepdim=True)
    out = []
    for k in range(FLOW_LEVELS):
        if k > 0:
            g0, g1 = F.avg_pool2d(g0, 2, 2), F.avg_pool2d(g1, 2, 2)
        flow = level_flow(g0, g1) * ((1 << k) / FLOW_UNIT)
        out.append(flow.clamp(-FLOW_CLAMP, FLOW_CLAMP).flatten(1))
    return torch.cat(out, 1)


class PoseExport(nn.Module):
    """fogvo_nets::PoseNet at test time: snippet (B, L, 3, H, W) -> poses (B, L-1, 6)."""

    def __init__(self, spec):
        super().__init__()
        enc = spec["encoder"]
        self.encoder = ResNetEncoder(enc["layers"], 2, enc["base_width"])
        ch = self.encoder.channels
        fdim, hidden = spec["feature_dim"], spec["lstm_hidden"]
        self.feature_dim = fdim
        # [r, r, r, t, t, t]: rotation_scale (when set) on the rotation, pose_scale on the rest.
        t_scale = float(spec["pose_scale"])
        r_scale = t_scale if spec.get("rotation_scale") is None else float(spec["rotation_scale"])
        self.register_buffer("scales", torch.tensor([r_scale] * 3 + [t_scale] * 3), persistent=False)
        self.flow_features = bool(spec.get("flow_features", False))
        self.fc1 = nn.Linear(ch[-1] + (FLOW_FEATURES if self.flow_features else 0), fdim)
        self.fc2 = nn.Linear(fdim, fdim)
        # lstm_layers = 0: the pose CNN (a regressor per pair, no initial-pose head, no LSTM).
        self.recurrent = spec["lstm_layers"] > 0
        if self.recurrent:
            self.init_pose = nn.Linear(fdim, POSE_DOF)
            self.lstm = nn.LSTM(
                fdim + POSE_DOF, hidden, spec["lstm_layers"], batch_first=True, bidirectional=True
            )
        self.regressor = nn.Linear(2 * hidden if self.recurrent else fdim, POSE_DOF)
        if spec["predict_masks"]:
            md = spec["mask_decoder"]
            self.mask_decoder = Decoder(ch, md["channels"], 1, md["use_skips"], md["upsample"])

    def forward(self, snippet):
        b, l, _, h, w = snippet.shape
        n = l - 1
        pairs = torch.cat([snippet[:, :n], snippet[:, 1:]], 2).reshape(b * n, 6, h, w)
        pooled = F.adaptive_avg_pool2d(self.encoder(pairs)[-1], 1).flatten(1)
        if self.flow_features:
            flow = cell_flow(snippet[:, :n].reshape(b * n, 3, h, w), snippet[:, 1:].reshape(b * n, 3, h, w))
            pooled = torch.cat([pooled, flow], 1)
        f = F.relu(self.fc2(F.relu(self.fc1(pooled))))
        if not self.recurrent:
            return (self.regressor(f) * self.scales).view(b, n, POSE_DOF)
        initial = (self.init_pose(f) * self.scales).view(b, n, POSE_DOF)
        previous = torch.cat([torch.zeros_like(initial[:, :1]), initial[:, : n - 1]], 1)
        hidden, _ = self.lstm(torch.cat([f.view(b, n, self.feature_dim), previous], 2))
        return self.regressor(hidden) * self.scales


def load_by_name(module, file, what):
    """Loads the safetensors `file` into `module`: every parameter and buffer set, every tensor used."""
    from safetensors.torch import load_file

    if not Path(file).is_file():
        fail(f"{what}: weights file {file} not found")
    tensors = {k: v for k, v in load_file(file).items() if not k.endswith("num_batches_tracked")}
    own = module.state_dict()
    own = {k: v for k, v in own.items() if not k.endswith("num_batches_tracked")}
    missing = sorted(set(own) - set(tensors))
    unexpected = sorted(set(tensors) - set(own))
    if missing or unexpected:
        fail(
            f"{what}: {file} does not match the architecture of the sidecar: "
            f"{len(missing)} missing (first: {missing[:3]}), {len(unexpected)} unexpected "
            f"(first: {unexpected[:3]})"
        )
    for k, v in tensors.items():
        if tuple(own[k].shape) != tuple(v.shape):
            fail(f"{what}: {file}: {k} has shape {list(v.shape)}, the architecture wants {list(own[k].shape)}")
    module.load_state_dict(tensors, strict=False)
    return len(tensors)


def export(module, example, path, input_name, output_names, dynamic):
    """torch.onnx.export (the torch.export-based exporter) with the named dynamic dimensions, written atomically."""
    from torch.export import Dim

    shapes = {input_name: {axis: Dim(name, min=lo, max=hi) for axis, (name, lo, hi) in dynamic.items()}}
    tmp = path.with_name(f".tmp-{path.name}")
    with warnings.catch_warnings():
        # torch.export's deprecation notices and nn.LSTM's flat-weights notice: library noise.
        warnings.simplefilter("ignore")
        program = torch.onnx.export(
            module,
            (example,),
            input_names=[input_name],
            output_names=output_names,
            dynamic_shapes=shapes,
            opset_version=ONNX_OPSET,
            dynamo=True,
            verbose=False,
        )
    program.save(str(tmp))
    tmp.replace(path)


def verify(out, reference, tolerance):
    """ONNX Runtime on the reference inputs against repro's outputs: max |difference| per output."""
    import numpy as np
    import onnxruntime as ort
    from safetensors.numpy import load_file

    ref = load_file(str(reference))
    result = {}
    for graph, inp, outs in [
        ("depth.onnx", "image", ["disparity", "depth"]),
        ("pose.onnx", "snippet", ["poses"]),
    ]:
        sess = ort.InferenceSession(str(out / graph), providers=["CPUExecutionProvider"])
        got = sess.run(outs, {inp: ref[inp]})
        for name, value in zip(outs, got):
            want = ref[name]
            if value.shape != want.shape:
                result[name] = {"shape": list(value.shape), "expected_shape": list(want.shape), "ok": False}
                continue
            diff = np.abs(value.astype(np.float64) - want.astype(np.float64))
            entry = {
                "max_abs": float(diff.max()),
                "max_rel": float((diff / np.maximum(np.abs(want), 1e-12)).max()),
                "max_value": float(np.abs(want).max()),
            }
            # Depth spans 0.1..100 m: compared relatively; disparity and poses absolutely.
            err = entry["max_rel"] if name == "depth" else entry["max_abs"]
            entry["ok"] = bool(err <= tolerance)
            result[name] = entry
    return result


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", required=True, type=Path, help="model.json written by `repro export`")
    ap.add_argument("--no-verify", action="store_true", help="skip the ONNX Runtime check")
    ap.add_argument("--tolerance", type=float, default=1e-4)
    a = ap.parse_args()
    try:
        spec = json.loads(a.spec.read_text())
    except (OSError, json.JSONDecodeError) as e:
        fail(f"{a.spec}: {e}")
    out = a.spec.parent
    torch.manual_seed(0)
    h, w = spec["input"]["height"], spec["input"]["width"]
    length = spec["pose"]["snippet_length"]

    depth = DepthExport(spec["depth"]).eval()
    n_depth = load_by_name(depth, spec["depth"]["weights"], "depth")
    pose = PoseExport(spec["pose"]).eval()
    n_pose = load_by_name(pose, spec["pose"]["weights"], "pose")

    # The exporter reports its progress on stdout, which carries only the final JSON line here.
    with torch.no_grad(), contextlib.redirect_stdout(sys.stderr):
        # The batch is dynamic in both graphs. H and W are those the run was trained at (the
        # decoder's skip shapes depend on them), and the snippet length L is fixed at export:
        # torch.export unrolls nn.LSTM over the time steps of the example, so the pose graph takes
        # exactly `snippet_length` frames (`repro export --snippet-length N` makes another).
        export(depth, torch.rand(2, 3, h, w), out / "depth.onnx", "image", ["disparity", "depth"],
               {0: ("batch", 1, 1024)})
        export(pose, torch.rand(2, length, 3, h, w), out / "pose.onnx", "snippet", ["poses"],
               {0: ("batch", 1, 1024)})
    report = {"depth_tensors": n_depth, "pose_tensors": n_pose, "opset": ONNX_OPSET,
              "torch": torch.__version__}
    ok = True
    if not a.no_verify:
        try:
            import onnxruntime

            report["onnxruntime"] = onnxruntime.__version__
        except ImportError:
            fail("onnxruntime is not installed in this Python (make setup installs it); or pass --no-verify")
        report["tolerance"] = a.tolerance
        report["outputs"] = verify(out, out / "reference.safetensors", a.tolerance)
        ok = all(v.get("ok", False) for v in report["outputs"].values())
    report["ok"] = ok
    print(json.dumps(report))
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
