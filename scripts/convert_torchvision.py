#!/usr/bin/env python3
"""Write torchvision's ImageNet weights as safetensors for fogvo-nets.

  convert_torchvision.py resnet18 OUT.safetensors    # ResNet-18 (pose encoder / small depth encoder)
  convert_torchvision.py resnet50 OUT.safetensors    # ResNet-50 (the paper's depth encoders)
  convert_torchvision.py vgg16    OUT.safetensors    # VGG-16 `features` only (perceptual loss)

The ResNet files drop `fc.*` and `num_batches_tracked` (fogvo's encoders have neither); the names
are torchvision's (`conv1.weight`, `layer1.0.downsample.0.weight`, ...), so they load into a
`ResNetEncoder` directly, or into a network's encoder with `LoadOptions::torchvision_encoder("encoder.")`
(the pose net's 6-channel conv1 is the RGB kernel repeated twice and halved). The VGG file keeps
torchvision's `features.{idx}.*` names.

It needs torchvision's pretrained weights: either cached already (TORCH_HOME) or downloadable from
where it runs. The tests do not use it. The file is written to a temporary name and renamed.
"""
import os
import sys

import torch
import torchvision
from safetensors.torch import save_file

WEIGHTS = {
    "resnet18": torchvision.models.ResNet18_Weights.IMAGENET1K_V1,
    "resnet50": torchvision.models.ResNet50_Weights.IMAGENET1K_V1,
    "vgg16": torchvision.models.VGG16_Weights.IMAGENET1K_V1,
}


def main():
    if len(sys.argv) != 3 or sys.argv[1] not in WEIGHTS:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    name, out = sys.argv[1], sys.argv[2]
    model = getattr(torchvision.models, name)(weights=WEIGHTS[name])
    state = model.state_dict()
    if name == "vgg16":
        keep = {k: v for k, v in state.items() if k.startswith("features.")}
    else:
        keep = {k: v for k, v in state.items()
                if not k.startswith("fc.") and not k.endswith("num_batches_tracked")}
    keep = {k: v.detach().float().contiguous() for k, v in keep.items()}
    tmp = out + ".partial"
    save_file(keep, tmp, metadata={"source": f"torchvision {torchvision.__version__} {WEIGHTS[name]}"})
    os.replace(tmp, out)
    n = sum(v.numel() for v in keep.values() if not v.dtype == torch.int64)
    print(f"{name}: {len(keep)} tensors, {n} values -> {out}")


if __name__ == "__main__":
    main()
