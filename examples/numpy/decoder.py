"""Evaluate a decoder exported by `idrag export` with numpy alone.

    python3 examples/numpy/decoder.py EXPORT(.npz|.safetensors) SHAPE X,Y[,Z] ...

prints one value f(z_SHAPE, x) per point, as JSON.
"""
import json, struct, sys
import numpy as np


def load(path):
    """The tensors and the architecture of an export (.npz or .safetensors)."""
    if path.endswith(".npz"):
        t = dict(np.load(path))
        arch = {"latent_in": int(t.pop("latent_in")), "dim": int(t.pop("dim"))}
        return t, arch
    with open(path, "rb") as f:
        n = struct.unpack("<Q", f.read(8))[0]
        header = json.loads(f.read(n))
        data = f.read()
    meta = header.pop("__metadata__", {})
    t = {k: np.frombuffer(data[v["data_offsets"][0]:v["data_offsets"][1]], "<f4").reshape(v["shape"])
         for k, v in header.items()}
    li = meta.get("latent_in", "none")
    return t, {"latent_in": -1 if li == "none" else int(li), "dim": int(meta["dim"])}


def decode(t, arch, z, x):
    """f(z, x) for points x of shape (n, dim): h = u = [z, x]; h = sin(W h + b) per
    hidden layer ([h, u] into layer latent_in); the last layer is linear."""
    u = np.concatenate([np.broadcast_to(z, (len(x), len(z))), x], 1).astype(np.float64)
    layers = sum(1 for k in t if k.endswith(".weight"))
    h = u
    for i in range(layers):
        if i == arch["latent_in"]:
            h = np.concatenate([h, u], 1)
        a = h @ t[f"layers.{i}.weight"].T.astype(np.float64) + t[f"layers.{i}.bias"]
        h = np.sin(a) if i < layers - 1 else a
    return h[:, 0]


if __name__ == "__main__":
    t, arch = load(sys.argv[1])
    z = t["latents"][int(sys.argv[2])]
    x = np.array([[float(v) for v in p.split(",")][: arch["dim"]] for p in sys.argv[3:]])
    print(json.dumps(decode(t, arch, z, x).tolist()))
