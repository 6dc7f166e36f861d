#!/usr/bin/env python3
"""PyTorch side of fogvo-nets' parity tests.

Builds torchvision's ResNet-18, ResNet-50 and VGG-16 `features` and a 2-layer bidirectional
torch.nn.LSTM with a fixed seed and random weights (nothing is downloaded), perturbs the batch-norm
parameters and running statistics so that they matter, and writes to OUT_DIR:

  <net>.safetensors     the state dict (torchvision names; ResNets keep `fc.*` and `num_batches_tracked`)
  <net>_io.safetensors  `input` and the reference outputs

  resnet18 / resnet50: input (1, 3, 64, 64) already ImageNet-normalised; f0 = relu(bn1(conv1 x)),
                       f1..f4 = layer1..layer4 (layer1 after the max pool)
  vgg16:               input (1, 3, 64, 64) normalised; out_3, out_25, out_30 = features[0..=k](x)
  lstm:                input (2, 4, 10); output (2, 4, 14) of LSTM(10, 7, 2 layers, bidirectional, batch_first)

Usage: nets_parity.py OUT_DIR
"""
import os
import sys

import torch
import torchvision
from safetensors.torch import save_file

SEED = 0
IMAGE_SHAPE = (1, 3, 64, 64)
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def perturb_batch_norms(model):
    for m in model.modules():
        if isinstance(m, torch.nn.BatchNorm2d):
            with torch.no_grad():
                m.weight.uniform_(0.5, 1.5)
                m.bias.uniform_(-0.2, 0.2)
                m.running_mean.uniform_(-0.2, 0.2)
                m.running_var.uniform_(0.5, 1.5)


def save(path, tensors):
    tmp = path + ".partial"
    save_file({k: v.detach().contiguous() for k, v in tensors.items()}, tmp)
    os.replace(tmp, path)


def image_input():
    x = torch.rand(IMAGE_SHAPE)
    mean = torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)
    return (x - mean) / std


def resnet(name, out_dir):
    model = getattr(torchvision.models, name)(weights=None).eval()
    perturb_batch_norms(model)
    x = image_input()
    with torch.no_grad():
        f0 = model.relu(model.bn1(model.conv1(x)))
        f1 = model.layer1(model.maxpool(f0))
        f2 = model.layer2(f1)
        f3 = model.layer3(f2)
        f4 = model.layer4(f3)
    save(os.path.join(out_dir, f"{name}.safetensors"), model.state_dict())
    save(os.path.join(out_dir, f"{name}_io.safetensors"),
         {"input": x, "f0": f0, "f1": f1, "f2": f2, "f3": f3, "f4": f4})


def vgg16(out_dir):
    features = torchvision.models.vgg.make_layers(torchvision.models.vgg.cfgs["D"]).eval()
    with torch.no_grad():
        for m in features.modules():
            if isinstance(m, torch.nn.Conv2d):
                torch.nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
                m.bias.uniform_(-0.1, 0.1)
    x = image_input()
    outs = {"input": x}
    with torch.no_grad():
        y = x
        for i, layer in enumerate(features):
            y = layer(y)
            if i in (3, 25, 30):
                outs[f"out_{i}"] = y
    state = {f"features.{k}": v for k, v in features.state_dict().items()}
    save(os.path.join(out_dir, "vgg16.safetensors"), state)
    save(os.path.join(out_dir, "vgg16_io.safetensors"), outs)


def lstm(out_dir):
    net = torch.nn.LSTM(10, 7, num_layers=2, bidirectional=True, batch_first=True).eval()
    x = torch.randn(2, 4, 10)
    with torch.no_grad():
        y, _ = net(x)
    save(os.path.join(out_dir, "lstm.safetensors"), net.state_dict())
    save(os.path.join(out_dir, "lstm_io.safetensors"), {"input": x, "output": y})


def main():
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    out_dir = sys.argv[1]
    os.makedirs(out_dir, exist_ok=True)
    torch.manual_seed(SEED)
    torch.set_num_threads(2)
    for name in ("resnet18", "resnet50"):
        resnet(name, out_dir)
    vgg16(out_dir)
    lstm(out_dir)
    print(f"torch {torch.__version__} torchvision {torchvision.__version__}: wrote {out_dir}")


if __name__ == "__main__":
    main()
