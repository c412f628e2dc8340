"""The Python package against the command line, numpy, and its own promises."""

import json
import shlex
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import idrag
from conftest import REPO


def read_obj(path):
    """Vertices and faces (0-based) of an OBJ file."""
    v, f = [], []
    for line in open(path):
        parts = line.split()
        if parts and parts[0] == "v":
            v.append([float(x) for x in parts[1:4]])
        elif parts and parts[0] == "f":
            f.append([int(x.split("/")[0]) - 1 for x in parts[1:4]])
    return np.array(v), np.array(f)


def spread(n, dim, seed=0):
    return np.random.default_rng(seed).uniform(-0.9, 0.9, (n, dim))


# --- the same numbers as the command line ------------------------------------------


def test_a_mesh_is_the_one_idrag_mesh_writes(cli, tmp_path):
    out = tmp_path / "table.obj"
    cli("mesh", "--model", "table", "--resolution", "64", "--out", out)
    want_v, want_f = read_obj(out)
    v, f = idrag.open("table").mesh(resolution=64)
    assert v.dtype == np.float32 and f.dtype == np.uint32
    assert v.shape == want_v.shape and f.shape == want_f.shape
    np.testing.assert_allclose(v, want_v, atol=1e-5)
    np.testing.assert_array_equal(f, want_f)


def test_a_probe_gives_idrag_probes_numbers(cli):
    points = spread(5, 3)
    args = ["probe", "--model", "checkpoints/tables", "--shape", "3", "--json"]
    for p in points:
        args += ["--point", ",".join(f"{x:.17g}" for x in p)]
    want = cli.json(*args)["points"]
    got = idrag.open("checkpoints/tables", shape=3).probe(points)
    for i, w in enumerate(want):
        assert got["value"][i] == pytest.approx(w["value"], abs=1e-12)
        np.testing.assert_allclose(got["gradient"][i], w["gradient"], atol=1e-12)
        np.testing.assert_allclose(got["hessian"][i], w["hessian"], atol=1e-9)
        np.testing.assert_allclose(got["curvatures"][i], w["curvatures"], rtol=1e-9, atol=1e-9)
    k = idrag.open("checkpoints/tables", shape=3).curvatures(points)
    np.testing.assert_allclose(k, [w["curvatures"] for w in want], rtol=1e-9, atol=1e-9)


def test_an_edit_gives_idrag_edits_theta(cli, tmp_path):
    cli("edit", "--model", "circle", "--spec", "circle-grow", "--out", tmp_path / "e")
    want = json.load(open(tmp_path / "e" / "report.json"))
    r = idrag.open("circle").edit("circle-grow")
    np.testing.assert_allclose(r.theta, want["theta"], rtol=0, atol=1e-12)
    assert r.report["energy_after"] == pytest.approx(want["energy_after"], rel=1e-9)
    cli("edit", "--model", "circle", "--spec", "circle-grow", "--baseline", "--out", tmp_path / "b")
    want = json.load(open(tmp_path / "b" / "report.json"))
    base = idrag.open("circle").baseline("circle-grow")
    np.testing.assert_allclose(base.theta, want["theta"], rtol=0, atol=1e-12)
    assert base.summary.startswith("baseline")
    assert "circle-grow" in [e["name"] for e in idrag.examples()]


def test_an_edits_theta_replayed_by_the_cli_gives_the_same_surface(cli, tmp_path):
    table = idrag.open("checkpoints/tables", shape=3)
    top = np.array([0.0, 0.0, 0.0])
    ys = np.linspace(1, -1, 2001)
    f = table.values(np.stack([0 * ys, ys, 0 * ys], 1))
    top[1] = ys[np.argmax(f < 0)]
    spec = {
        "constraints": [{"kind": "drag", "source": top.tolist(), "target": (top + [0, 0.04, 0]).tolist()}],
        "solver": {"method": "lm"},
    }
    r = table.edit(spec)
    assert not np.allclose(r.theta, table.theta)
    latent = tmp_path / "latent.json"
    latent.write_text(json.dumps({"latent": r.theta.tolist()}))
    cli("mesh", "--model", "checkpoints/tables", "--latent", latent, "--resolution", "64", "--out", tmp_path / "a.obj")
    want_v, want_f = read_obj(tmp_path / "a.obj")
    v, faces = r.model.mesh(resolution=64)
    assert v.shape == want_v.shape
    np.testing.assert_allclose(v, want_v, atol=1e-5)
    np.testing.assert_array_equal(faces, want_f)


def test_a_live_drag_follows_its_target_and_releases_the_edit_the_cli_replays(cli, tmp_path):
    import time

    table = idrag.open("table")
    source = [0.0, 0.375, 0.0]
    drag = table.live({"constraints": [{"kind": "drag", "source": source, "target": source}]})
    deadline = time.time() + 10
    while drag.frame() is None and time.time() < deadline:
        time.sleep(0.01)
    v0, f0 = drag.frame()
    assert v0.dtype == np.float32 and v0.shape[1] == 3 and f0.dtype == np.uint32 and f0.max() < len(v0)
    for k in range(1, 21):
        drag.move([0.0, 0.375 + 0.002 * k, 0.0])
        time.sleep(0.015)
    time.sleep(0.3)
    v, f = drag.frame()
    assert v[:, 1].max() > v0[:, 1].max() + 0.025, "the carried top rose"
    assert drag.frames > 1 and drag.theta is not None
    assert drag.note is None or "off the surface" in drag.note
    assert drag.error is None or 0 <= drag.error < 0.05
    with pytest.raises(ValueError, match="3 finite numbers"):
        drag.move([0.0, 0.4])
    r = drag.release()
    with pytest.raises(ValueError, match="ended"):
        drag.move([0.0, 0.4, 0.0])
    # The release is the edit `idrag edit` runs for the released target.
    spec = tmp_path / "spec.json"
    spec.write_text(json.dumps({"constraints": [{"kind": "drag", "source": source, "target": [0.0, 0.415, 0.0]}]}))
    cli("edit", "--model", "table", "--spec", spec, "--out", tmp_path / "e")
    want = json.load(open(tmp_path / "e" / "report.json"))
    np.testing.assert_allclose(r.theta, want["theta"], rtol=0, atol=1e-9)
    # A cancelled drag solves nothing.
    other = table.live({"constraints": [{"kind": "drag", "source": source, "target": source}]})
    other.cancel()
    with pytest.raises(ValueError, match="ended"):
        other.release()


# --- against numpy -------------------------------------------------------------------


def test_a_decoders_values_are_numpys_on_the_exported_weights(cli, tmp_path):
    sys.path.insert(0, str(REPO / "examples" / "numpy"))
    import decoder

    export = tmp_path / "tables.npz"
    cli("export", "--checkpoint", "checkpoints/tables", "--out", export)
    t, arch = decoder.load(str(export))
    x = spread(1000, 3)
    want = decoder.decode(t, arch, t["latents"][3], x)
    got = idrag.open("checkpoints/tables", shape=3).values(x)
    np.testing.assert_allclose(got, want, atol=1e-5)
    # A latent given as numbers is the same model.
    same = idrag.open("checkpoints/tables", latent=t["latents"][3]).values(x)
    np.testing.assert_array_equal(same, got)


def test_gradients_match_central_differences_of_values():
    m = idrag.open("checkpoints/glyphs", shape=1)
    x = spread(50, 2)
    h = 1e-3
    g = m.gradients(x)
    fd = np.stack(
        [(m.values(x + h * e) - m.values(x - h * e)) / (2 * h) for e in np.eye(2)], 1
    )
    np.testing.assert_allclose(g, fd, atol=2e-2 * np.abs(fd).max())


def test_float32_and_float64_points_give_the_same_values():
    m = idrag.open("checkpoints/tables", shape=0)
    x = spread(300, 3)
    np.testing.assert_array_equal(m.values(x), m.values(x.astype(np.float32)))
    # Not contiguous: a column slice.
    wide = np.concatenate([x, x], 1).astype(np.float32)[:, :3]
    np.testing.assert_array_equal(m.values(wide), m.values(x))


def layouts(x):
    """The same (N, 3) points in every layout numpy makes, float32 and float64: C and
    Fortran order, a transpose's transpose, a column slice, a row slice with a step,
    and negative strides (a reversed copy reversed back in place)."""
    out = {}
    for dtype in (np.float32, np.float64):
        c = np.ascontiguousarray(x, dtype=dtype)
        out[f"{dtype.__name__} C"] = c
        out[f"{dtype.__name__} F"] = np.asfortranarray(c)
        out[f"{dtype.__name__} vstack.T"] = np.vstack([c[:, 0], c[:, 1], c[:, 2]]).T
        out[f"{dtype.__name__} column slice"] = np.concatenate([c, c], 1)[:, 3:]
        out[f"{dtype.__name__} column step"] = np.repeat(c, 2, axis=1)[:, ::2]
        out[f"{dtype.__name__} row step"] = np.repeat(c, 2, axis=0)[::2]
        out[f"{dtype.__name__} negative strides"] = c[::-1, ::-1][::-1, ::-1]
        out[f"{dtype.__name__} reversed rows"] = c[::-1][::-1]
    return out


def test_every_numpy_layout_gives_the_c_order_result_for_every_call_that_takes_points():
    m = idrag.open("checkpoints/tables", shape=0)
    x = spread(200, 3, seed=5)
    c = np.ascontiguousarray(x, dtype=np.float32)
    want = {
        "values": m.values(c),
        "gradients": m.gradients(c),
        "curvatures": m.curvatures(x[:8]),
        "probe": m.probe(x[:8])["gradient"],
    }
    assert not np.array_equal(want["values"], m.values(np.asfortranarray(c)[::-1])), "the check can fail"
    for name, a in layouts(x).items():
        assert not (name.endswith(" F") and a.flags.c_contiguous), "the Fortran layout is one"
        np.testing.assert_array_equal(m.values(a), want["values"], err_msg=name)
        np.testing.assert_array_equal(m.gradients(a), want["gradients"], err_msg=name)
        np.testing.assert_allclose(m.curvatures(a[:8]), want["curvatures"], rtol=1e-6, atol=1e-6, err_msg=name)
        np.testing.assert_allclose(m.probe(a[:8])["gradient"], want["probe"], rtol=1e-6, atol=1e-7, err_msg=name)
    # A 2D model's points too.
    g = idrag.open("checkpoints/glyphs", shape=1)
    y = spread(100, 2, seed=6)
    want2 = g.values(np.ascontiguousarray(y, dtype=np.float32))
    for a in (np.asfortranarray(y, dtype=np.float32), np.vstack([y[:, 0], y[:, 1]]).T.astype(np.float32), y[::-1][::-1]):
        np.testing.assert_array_equal(g.values(a), want2)


def test_a_live_drag_through_a_throttled_link_streams_within_the_link_and_ends():
    """The studio's binary stream read through a proxy at 4 Mbit/s (python/bench's
    throttled drag, the tables checkpoint): offsets frames while the mouse moves,
    no more bytes a second than the link carries, and the final surface after
    release. (The rate at 20 Mbit/s is that script's figure, not a test's.)"""
    import socket

    from conftest import REPO, idrag_binary

    sys.path.insert(0, str(REPO / "python" / "bench"))
    import live_throttled

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    f = live_throttled.drag_through(
        idrag_binary(), "checkpoints/tables", 0, [0.0, 0.360494, 0.0], 0.14, 4.0, port
    )
    assert f["formats"].get("offsets", 0) >= 5, f
    assert f["mb_per_second"] <= 0.5 * 1.1, f
    assert f["to_final"] is not None, f


def test_ctrl_c_stops_a_long_values_call_between_chunks():
    """A SIGINT while values() runs on many points is raised at once, not after the
    call; measured against the same call's own time on a tenth of the rows."""
    script = (
        "import time, numpy as np, idrag\n"
        "m = idrag.open('checkpoints/tables', shape=0)\n"
        "x = np.random.default_rng(0).uniform(-0.9, 0.9, (2_000_000, 3)).astype(np.float32)\n"
        "t = time.perf_counter(); m.values(x[:200_000]); tenth = time.perf_counter() - t\n"
        "print(tenth, flush=True)\n"
        "for call in (m.values, m.gradients):\n"
        "    print('start', flush=True)\n"
        "    try:\n"
        "        call(x)\n"
        "        print('finished', time.perf_counter(), flush=True)\n"
        "    except KeyboardInterrupt:\n"
        "        print('interrupted', time.perf_counter(), flush=True)\n"
    )
    p = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    tenth = float(p.stdout.readline())
    for _ in range(2):
        assert p.stdout.readline().strip() == "start"
        time.sleep(min(0.3, tenth))
        sent = time.perf_counter()
        p.send_signal(signal.SIGINT)
        word, at = p.stdout.readline().split()
        assert word == "interrupted", "the call ran to its end"
        # The whole call takes about ten times `tenth` (gradients longer); the stop
        # comes within a chunk of rows, far sooner.
        assert float(at) - sent < 0.3 * 10 * tenth + 0.2, (float(at) - sent, tenth)
    p.communicate(timeout=60)


# --- refusals ------------------------------------------------------------------------


@pytest.mark.parametrize(
    "points, error, words",
    [
        (np.zeros((4, 2)), ValueError, "shape (N, 3)"),
        (np.zeros(3), ValueError, "shape (N, 3)"),
        (np.zeros((4, 3), dtype=np.int64), TypeError, "float32 or float64"),
        (np.array([[0, 0, 0], [0, np.nan, 0]], dtype=np.float32), ValueError, "points[1]"),
        (np.array([[0, 0, np.inf]]), ValueError, "NaN or infinite"),
        # Finite as float64, infinite as the float32 the model is evaluated in.
        (np.array([[0, 0, 0], [0, 0, 1e39]]), ValueError, "points[1] holds 1e39, beyond what float32 holds"),
    ],
)
def test_bad_points_are_refused(points, error, words):
    m = idrag.open("table")
    for call in (m.values, m.gradients, m.curvatures):
        with pytest.raises(error, match=None) as e:
            call(points)
        assert words in str(e.value)


def test_errors_carry_the_librarys_message():
    with pytest.raises(ValueError, match="no-such-model"):
        idrag.open("no-such-model")
    with pytest.raises(ValueError, match="shape"):
        idrag.open("checkpoints/tables")
    with pytest.raises(ValueError, match="has 3 numbers"):
        idrag.open("checkpoints/tables", latent=[0.0, 1.0, 2.0])
    with pytest.raises(ValueError, match="latent is given with a shape"):
        idrag.open("checkpoints/tables", shape=1, latent=np.zeros(32))
    with pytest.raises(ValueError, match="param .*procedural"):
        idrag.open("checkpoints/tables", latent=np.zeros(32), params={"height": 1.0})
    with pytest.raises(ValueError, match="latent is for checkpoints"):
        idrag.open("table", latent=np.zeros(32))
    with pytest.raises(ValueError, match="NaN"):
        idrag.open("checkpoints/tables", latent=np.full(32, np.nan))
    with pytest.raises(ValueError, match="is a mesh"):
        idrag.open(str(REPO / "tests/data/meshes/fandisk.obj")).edit("circle-grow")
    with pytest.raises(ValueError, match="resolution"):
        idrag.open("table").mesh(resolution=1)
    with pytest.raises(OSError, match="missing.json"):
        idrag.open("checkpoints/tables", latent="missing.json")
    with pytest.raises(ValueError, match="path"):
        idrag.open("table").curvatures(np.zeros((1, 3)), path="slow")


def test_latents_beyond_the_training_codes_or_float32_or_complex_are_refused():
    with pytest.raises(ValueError, match="latent lies 1e30 spreads|latent lies .*e\\+?\\d+ spreads"):
        idrag.open("checkpoints/tables", latent=[1e30] * 32)
    with pytest.raises(ValueError, match=r"latent\[0\] holds 1e39, beyond float32"):
        idrag.open("checkpoints/tables", latent=[1e39] + [0.0] * 31)
    with pytest.raises(TypeError, match="complex"):
        idrag.open("checkpoints/tables", latent=np.zeros(32) + 1j)
    with pytest.raises(TypeError, match="real numbers"):
        idrag.open("checkpoints/tables", latent=["a"] * 32)
    # A training code, and one a little beyond the farthest of them, open.
    codes = np.array([idrag.open("checkpoints/tables", shape=i).theta for i in range(4)])
    far = codes[0] + 3 * (codes[0] - codes.mean(0))
    assert np.isfinite(idrag.open("checkpoints/tables", latent=far).values(np.zeros((1, 3)))).all()


def test_shape_is_a_whole_number_and_not_a_bool():
    with pytest.raises(ValueError, match="shape must be a training shape's index, 0 or more, not -1"):
        idrag.open("checkpoints/tables", shape=-1)
    with pytest.raises(TypeError, match="not True"):
        idrag.open("checkpoints/tables", shape=True)
    with pytest.raises(TypeError, match="whole number"):
        idrag.open("checkpoints/tables", shape=1.0)
    one = idrag.open("checkpoints/tables", shape=np.int64(1))
    np.testing.assert_array_equal(one.theta, idrag.open("checkpoints/tables", shape=1).theta)


def test_a_path_that_is_no_model_is_named_as_what_it_is(tmp_path):
    import os

    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    loop = tmp_path / "loop"
    os.symlink(loop, loop)
    for path, words in [
        (fifo, "pipe, device or socket"),
        ("/dev/null", "pipe, device or socket"),
        (loop, "symbolic links"),
        (tmp_path / "missing" / "model", "No such file"),
    ]:
        with pytest.raises(OSError, match=words) as e:
            idrag.open(str(path))
        assert str(path) in str(e.value)
    with pytest.raises(ValueError, match="unknown model"):
        idrag.open("no-such-model")


def test_a_spec_dict_takes_numpy_values_and_names_a_bad_field():
    circle = idrag.open("circle")
    source = np.array([0.5, 0.0])
    spec = {
        "constraints": [{"kind": "drag", "source": source, "target": source + np.float64(0.05)}],
        "solver": {"iterations": np.int64(40)},
    }
    as_lists = {
        "constraints": [{"kind": "drag", "source": [0.5, 0.0], "target": [0.55, 0.05]}],
        "solver": {"iterations": 40},
    }
    np.testing.assert_array_equal(circle.edit(spec).theta, circle.edit(as_lists).theta)
    spec["constraints"][0]["target"] = [0.55, float("nan")]
    with pytest.raises(ValueError, match=r'spec\["constraints"\]\[0\]\["target"\]\[1\] is NaN'):
        circle.edit(spec)
    with pytest.raises(TypeError, match=r'spec\["constraints"\] is set'):
        circle.edit({"constraints": {1, 2}})
    with pytest.raises(ValueError, match="direction.*no length"):
        circle.edit({"constraints": [{"kind": "drag", "source": [0.5, 0], "target": [0.55, 0], "direction": [0, 0]}]})


def test_a_progress_that_cannot_be_called_is_refused_before_the_work():
    m = idrag.open("checkpoints/tables", shape=0)
    start = time.perf_counter()
    with pytest.raises(TypeError, match="progress must be callable"):
        m.mesh(resolution=256, progress=5)
    assert time.perf_counter() - start < 1.0, "refused before meshing"
    with pytest.raises(TypeError, match="progress must be callable"):
        idrag.open("circle").edit("circle-grow", progress="yes")


def test_numbers_that_fail_raise_numerical_error():
    glyph = idrag.open("checkpoints/glyphs", shape=0)
    xs = np.linspace(-1, 1, 2001)
    line = np.stack([xs, 0 * xs], 1)
    source = line[np.argmax(glyph.values(line) < 0)]
    # Adam with an absurd step throws the code to where the latent prior overflows.
    spec = {
        "constraints": [{"kind": "drag", "source": source.tolist(), "target": (source - [0.05, 0]).tolist()}],
        "solver": {"method": "adam", "learning_rate": 1e200, "iterations": 20},
    }
    with pytest.raises(idrag.NumericalError, match="NaN or infinite"):
        glyph.edit(spec)


# --- long calls ----------------------------------------------------------------------


def test_a_python_thread_runs_while_a_mesh_is_computed():
    m = idrag.open("checkpoints/tables", shape=1)
    ticks = []
    running = threading.Event()

    def count():
        running.set()
        while not done.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.001)

    done = threading.Event()
    t = threading.Thread(target=count)
    t.start()
    running.wait()
    start = time.perf_counter()
    m.mesh(resolution=192)
    end = time.perf_counter()
    done.set()
    t.join()
    during = [x for x in ticks if start < x < end]
    assert end - start > 0.1, "the mesh took too little time to tell"
    # With the GIL held the thread would not tick at all until the mesh returned.
    assert len(during) >= 10, f"{len(during)} ticks in {end - start:.2f} s"


def test_progress_is_told_and_an_exception_in_it_stops_the_call():
    seen = []
    idrag.open("circle").edit("circle-grow", progress=seen.append)
    assert seen and seen[0]["stage"] == "edit" and "energy" in seen[0]

    def stop(event):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        idrag.open("checkpoints/tables", shape=0).mesh(progress=stop)


def test_gen_train_reconstruct_eval_and_a_stopped_training_resumes(tmp_path):
    data = tmp_path / "data"
    manifest = idrag.gen("circle", count=3, out=data, samples=2000, seed=1)
    assert len(manifest["shapes"]) == 3
    config = tmp_path / "config.json"
    config.write_text(json.dumps({
        "decoder": {"dim": 2, "latent": 4, "hidden": 16, "layers": 2},
        "epochs": 3, "shapes_per_batch": 3, "samples_per_shape": 256, "checkpoint_every": 10,
    }))
    events = []

    def stop_in_epoch_two(e):
        events.append(e)
        if e["stage"] == "step" and e["epoch"] == 1:
            raise KeyboardInterrupt

    run = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        idrag.train(data, run, config=config, progress=stop_in_epoch_two)
    assert (run / "latest.json").is_file(), "the stopped run left a checkpoint"
    resumed = idrag.train(data, run, resume=True)
    assert resumed["epochs"] == 3 and not resumed["stopped"]
    full = idrag.train(data, tmp_path / "full", config=config)
    assert full["loss"] == resumed["loss"], "the resumed run ends where an uninterrupted one does"

    fit = idrag.reconstruct(run, data / f"{manifest['shapes'][0]['file']}", iterations=5)
    assert fit.latent.shape == (4,) and np.isfinite(fit.loss)
    assert fit.model.dim == 2
    report = idrag.eval(run, shapes=2, resolution=32)
    assert report["metric"] == "iou" and len(report["shapes"]) == 2


def test_a_datasets_recorded_command_remakes_it_with_the_cli(cli, tmp_path):
    made = idrag.gen("glyph", count=2, out=tmp_path / "py", samples=1000, seed=4)
    args = shlex.split(made["command"])
    assert args[0] == "idrag"
    cli(*args[1:], "--out", tmp_path / "cli")
    again = json.load(open(tmp_path / "cli" / "manifest.json"))
    assert again["command"] == made["command"]
    assert [e["crc32"] for e in again["shapes"]] == [e["crc32"] for e in made["shapes"]]


def test_ctrl_c_stops_a_training_at_an_epochs_end_and_leaves_it_resumable(tmp_path):
    data, run = tmp_path / "data", tmp_path / "run"
    idrag.gen("circle", count=2, out=data, samples=1000, seed=2)
    config = tmp_path / "config.json"
    config.write_text(json.dumps({
        "decoder": {"dim": 2, "latent": 4, "hidden": 16, "layers": 2},
        "epochs": 100000, "shapes_per_batch": 2, "samples_per_shape": 128, "checkpoint_every": 100000,
    }))
    script = (
        "import idrag\n"
        "def tell(e):\n"
        "    if e['stage'] == 'epoch' and e['epoch'] == 3: print('epoch 3', flush=True)\n"
        f"idrag.train({str(data)!r}, {str(run)!r}, config={str(config)!r}, progress=tell)\n"
    )
    p = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "epoch 3"
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode != 0 and "KeyboardInterrupt" in err, err
    latest = json.load(open(run / "latest.json"))
    stopped_at = latest["epoch"]
    assert 3 <= stopped_at < 100000, "a checkpoint where it stopped, long before the end"
    more = idrag.train(data, run, epochs=stopped_at + 2, resume=True)
    assert more["epochs"] == stopped_at + 2 and not more["stopped"]


# --- the example ---------------------------------------------------------------------


def test_the_example_script_drags_the_table_top_up(tmp_path):
    p = subprocess.run(
        [sys.executable, "examples/python/drag_table.py", str(tmp_path)],
        cwd=REPO, capture_output=True, text=True,
    )
    assert p.returncode == 0, p.stderr
    import trimesh

    before = trimesh.load(tmp_path / "before.obj")
    after = trimesh.load(tmp_path / "after.obj")
    assert after.bounds[1][1] == pytest.approx(before.bounds[1][1] + 0.05, abs=0.01)
    assert "moved up 0.05" in p.stdout
