"""The reference edit (docs/method.md, "Reference problems") in JAX + Optax (the paper's stack), to time it on
the same machine in the same session as `idrag bench edit`.

    pip install jax optax numpy
    python3 examples/jax/reference_edit.py tests/data/bench/mid3d_init.npz

Prints compile seconds, median ms per jit-compiled step, seconds for 2000 steps,
and the agreement with the npz's reference outputs.
"""
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

d = np.load(sys.argv[1])
steps = int(sys.argv[2]) if len(sys.argv) > 2 else 2000
layers = []
i = 0
while f"W{i}" in d:
    layers.append((jnp.asarray(d[f"W{i}"]), jnp.asarray(d[f"b{i}"])))
    i += 1
z0 = jnp.asarray(d["z0"])
p, q, r, s = (jnp.asarray(d[k]) for k in "pqrs")
dim = p.shape[0]


def f(z, x):
    h = jnp.concatenate([z, x])
    for k, (w, b) in enumerate(layers):
        a = w @ h + b
        if k == 0:
            h = jnp.sin(30.0 * a)
        elif k < len(layers) - 1:
            h = jnp.sin(a)
        else:
            h = a
    return h[0]


def curvatures(z, x):
    g = jax.grad(f, argnums=1)(z, x)
    H = jax.hessian(f, argnums=1)(z, x)
    n2 = jnp.maximum(g @ g, 1e-24)
    if dim == 2:
        fx, fy = g
        num = fy * fy * H[0, 0] - 2 * fx * fy * H[0, 1] + fx * fx * H[1, 1]
        return jnp.array([num / n2**1.5])
    nrm = jnp.sqrt(n2)
    n = g / nrm
    P = jnp.eye(3) - jnp.outer(n, n)
    G = P @ H @ P / nrm
    T = jnp.trace(G)
    D = jnp.maximum(2 * jnp.sum(G * G) - T * T, 0.0)
    root = jnp.sqrt(D + 1e-12)
    return jnp.array([(T + root) / 2, (T - root) / 2])


def normal(z, x):
    g = jax.grad(f, argnums=1)(z, x)
    return g / jnp.sqrt(jnp.maximum(g @ g, 1e-24))


f0p, k0p = f(z0, p), curvatures(z0, p)
f0r, n0r = f(z0, r), normal(z0, r)
k0s = curvatures(z0, s)


def energy(params):
    z, x = params
    e = (f(z, q) - f0p) ** 2 + 0.01 * jnp.sum((curvatures(z, q) - k0p) ** 2)
    e += (f(z, r) - f0r) ** 2 + 0.01 * (1 - (normal(z, r) @ n0r) ** 2)
    e += 0.01 * jnp.sum((curvatures(z, x) - k0s) ** 2)
    return e


opt = optax.adam(1e-3)


@jax.jit
def step(params, state):
    e, g = jax.value_and_grad(energy)(params)
    u, state = opt.update(g, state, params)
    return optax.apply_updates(params, u), state, e


params = (z0, s)
state = opt.init(params)
t = time.perf_counter()
params, state, e = step(params, state)
jax.block_until_ready(e)
compile_s = time.perf_counter() - t
params, state = (z0, s), opt.init((z0, s))
trace, times = [], []
t0 = time.perf_counter()
for _ in range(steps):
    t = time.perf_counter()
    params, state, e = step(params, state)
    e.block_until_ready()
    times.append((time.perf_counter() - t) * 1e3)
    trace.append(float(e))
total = time.perf_counter() - t0
dz = float(jnp.linalg.norm(params[0] - z0))
ref_dz = float(np.linalg.norm(d["final_z"] - d["z0"]))
print(f"compile_seconds {compile_s:.2f}")
print(f"ms_per_step_median {np.median(times):.3f}")
print(f"total_seconds {total:.3f} ({steps} steps)")
print(f"initial_energy {trace[0]:.6e} reference {float(d['initial_loss']):.6e}")
print(f"dz {dz:.5f} reference {ref_dz:.5f}")
