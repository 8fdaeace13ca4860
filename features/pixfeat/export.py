"""ONNX export of the feature network and the fixture that ties the Rust runtime to it.

The fixture is a 48 x 64 crop of a held-out template image and the network's four outputs on it, computed here by
torch: `fixture.json` names the shapes, `fixture.f32` holds the input then the outputs in that order, little-endian
float32, row-major (N, C, H, W). The Rust test runs the ONNX file on the input and compares (tolerance 1e-5).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from . import data, model


def export(net: torch.nn.Module, onnx_path: Path, fixture_stem: Path, bank: dict) -> dict:
    net.eval()
    names = [f"s{s}" for s in model.STRIDES]
    axes = {"image": {0: "n", 2: "h", 3: "w"}}
    for s in names:
        axes[s] = {0: "n", 2: f"h_{s}", 3: f"w_{s}"}
    tmp = onnx_path.with_name(onnx_path.name + ".tmp")
    torch.onnx.export(net, torch.rand(1, 3, 64, 64), str(tmp), input_names=["image"], output_names=names,
                      dynamic_axes=axes, opset_version=17, dynamo=False)
    tmp.replace(onnx_path)
    g = torch.Generator().manual_seed(424242)
    A, _, _, _ = data.make_batch(g, bank, 1, 128)
    x = A[:, :, 40:88, 32:96].contiguous()
    with torch.no_grad():
        outs = net(x)
    blob = [x.numpy().astype("<f4").ravel()] + [o.numpy().astype("<f4").ravel() for o in outs]
    fixture_stem.with_suffix(".f32").write_bytes(np.concatenate(blob).tobytes())
    meta = {"input": {"name": "image", "shape": list(x.shape)},
            "outputs": [{"name": n, "stride": s, "shape": list(o.shape)} for n, s, o in zip(names, model.STRIDES, outs)],
            "data": fixture_stem.with_suffix(".f32").name,
            "order": "input then outputs, little-endian float32, row-major (N, C, H, W)"}
    fixture_stem.with_suffix(".json").write_text(json.dumps(meta, indent=1) + "\n")
    # the exported graph against torch on the fixture (the same check the Rust test makes, here with onnxruntime)
    import onnxruntime as ort
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    sess = ort.InferenceSession(str(onnx_path), so, providers=["CPUExecutionProvider"])
    got = sess.run(None, {"image": x.numpy()})
    err = max(float(np.abs(a - b.numpy()).max()) for a, b in zip(got, outs))
    return {"json": fixture_stem.with_suffix(".json").name, "onnxruntime_max_abs_diff": err}
