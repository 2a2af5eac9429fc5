"""gyrofree.reconstruct against `gyrofree reconstruct` on the same files (bit for bit), against
the true motion on exact data, and its errors, GIL release and Ctrl-C."""

import os
import signal
import threading
import time

import numpy as np
import pytest

import gyrofree
from conftest import motion_of, random_layout, read_csv, write_layout_csv

PROFILE = """
samples = 400
dt = 0.002
initial_rate = [1.0, -2.0, 3.0]
integrator = "cubic"
[accel_x]
kind = "sines"
terms = [{ amplitude = 3.0, frequency = 2.0 }]
[accel_z]
kind = "constant"
value = 9.81
[ang_accel_x]
kind = "sines"
terms = [{ amplitude = 20.0, frequency = 3.0, phase = 0.5 }]
[ang_accel_y]
kind = "sines"
terms = [{ amplitude = 15.0, frequency = 1.5 }]
[ang_accel_z]
kind = "sines"
terms = [{ amplitude = 10.0, frequency = 2.5, phase = 1.0 }]
"""


@pytest.fixture(scope="module")
def record(tmp_path_factory, cli):
    """A 12-sensor layout, a smooth tumbling motion and noisy data, written by the CLI."""
    d = tmp_path_factory.mktemp("recon")
    pos, dirs = random_layout(12, seed=4)
    lay = write_layout_csv(d / "layout.csv", pos, dirs)
    prof = d / "p.toml"
    prof.write_text(PROFILE)
    r = cli("simulate", "--layout", lay, "--profile", prof, "--noise", "0.01", "--seed", "5",
            "--motion", d / "motion.csv", "--data", d / "data.csv")
    assert r.returncode == 0, r.stderr
    r = cli("simulate", "--layout", lay, "--profile", prof,
            "--motion", d / "motion.csv", "--data", d / "exact.csv")
    assert r.returncode == 0, r.stderr
    return d


def data_of(layout, path):
    cols = read_csv(path)
    return cols["t"], np.column_stack([cols[n] for n in layout.names])


@pytest.mark.parametrize("solver", [None, "auto", "pencil", "ml", "linear", "vreeburg"])
@pytest.mark.parametrize("noise_sigma", [None, 0.01])
@pytest.mark.parametrize("file", ["data.csv", "exact.csv"])
def test_bit_for_bit_with_the_cli(record, cli, solver, noise_sigma, file):
    lay = gyrofree.Layout.from_csv(record / "layout.csv")
    t, y = data_of(lay, record / file)
    w0 = [1.0, -2.0, 3.0]
    args = ["reconstruct", "--layout", record / "layout.csv", "--data", record / file,
            "--initial-rate", "1,-2,3", "-o", record / "out.csv"]
    if solver:
        args += ["--solver", solver]
    if noise_sigma:
        args += ["--noise-sigma", noise_sigma]
    r = cli(*args)
    if r.returncode != 0:
        # The solver failed at a sample (vreeburg, its documented weakness): the same failure
        # with the CLI's sentence after its file and line, ValueError where the CLI exits 2
        # (the data's fault), RuntimeError where it exits 1.
        reason = r.stderr.strip().split(": ", 2)[2]
        kind = ValueError if r.returncode == 2 else RuntimeError
        with pytest.raises(kind) as e:
            gyrofree.reconstruct(lay, y, t=t, solver=solver, initial_rate=w0,
                                 noise_sigma=noise_sigma)
        assert str(e.value).endswith(reason), (str(e.value), reason)
        assert solver == "vreeburg", r.stderr  # docs/reconstruction.md
        return
    assert r.returncode == 0, r.stderr
    ref = read_csv(record / "out.csv")
    out = gyrofree.reconstruct(lay, y, t=t, solver=solver, initial_rate=w0,
                               noise_sigma=noise_sigma)
    expected_keys = {"t", "accel", "ang_accel", "ang_rate"} | (set(ref) - {
        f"{p}_{a}" for p in ("accel", "ang_accel", "ang_rate") for a in "xyz"})
    assert set(out) == expected_keys
    for key, value in out.items():
        if value.ndim == 2:
            want = np.column_stack([ref[f"{key}_{a}"] for a in "xyz"])
        else:
            want = ref[key]
        # Bit for bit: the same code on the same float64 (NaN never appears; inf compares equal).
        assert value.dtype == np.float64
        np.testing.assert_array_equal(value, want, err_msg=f"{solver} {key}")


def test_exact_on_exact_data(record):
    lay = gyrofree.Layout.from_csv(record / "layout.csv")
    t, y = data_of(lay, record / "exact.csv")
    truth = motion_of(read_csv(record / "motion.csv"))
    out = gyrofree.reconstruct(lay, y, t=t, initial_rate=truth["ang_rate"][0])
    scale = np.abs(truth["ang_rate"]).max()  # ~ 5 rad/s
    # Exact outputs are written to shortest round-trip text: only rounding of the solve remains.
    assert np.abs(out["ang_rate"] - truth["ang_rate"]).max() < 1e-9 * scale
    assert np.abs(out["accel"] - truth["accel"]).max() < 1e-8 * 10
    np.testing.assert_array_equal(out["t"], t)


def test_fortran_order_and_dt(record):
    lay = gyrofree.Layout.from_csv(record / "layout.csv")
    t, y = data_of(lay, record / "data.csv")
    c = gyrofree.reconstruct(lay, np.ascontiguousarray(y), t=t, initial_rate=[1, -2, 3])
    f = gyrofree.reconstruct(lay, np.asfortranarray(y), t=t, initial_rate=[1, -2, 3])
    strided = np.zeros((y.shape[0], 2 * y.shape[1]))
    strided[:, ::2] = y
    s = gyrofree.reconstruct(lay, strided[:, ::2], t=t, initial_rate=[1, -2, 3])
    dt = gyrofree.reconstruct(lay, y, dt=0.002, initial_rate=[1, -2, 3])
    np.testing.assert_array_equal(dt["t"], np.arange(len(t)) * 0.002)
    for k in c:
        np.testing.assert_array_equal(c[k], f[k])
        np.testing.assert_array_equal(c[k], s[k])
    # t = i·0.002 is what the simulator wrote, so dt gives the same record.
    np.testing.assert_array_equal(c["ang_rate"], dt["ang_rate"])


def test_bad_input_raises_value_error_with_the_cli_sentence(record, cli, tmp_path):
    lay = gyrofree.Layout.from_csv(record / "layout.csv")
    t, y = data_of(lay, record / "data.csv")
    # An unknown solver: the CLI's sentence, naming the layout file.
    r = cli("reconstruct", "--layout", record / "layout.csv", "--data", record / "data.csv",
            "--solver", "nope", "-o", tmp_path / "o.csv")
    assert r.returncode == 2
    sentence = r.stderr.strip().removeprefix("gyrofree: ")
    with pytest.raises(ValueError) as e:
        gyrofree.reconstruct(lay, y, t=t, solver="nope")
    assert str(e.value) == sentence
    # A non-finite output and a time that does not increase: the driver's sentences.
    bad = y.copy()
    bad[7, 2] = np.nan
    with pytest.raises(ValueError, match=r"data row 7 .*output 3 of the sample at t = .* is not finite"):
        gyrofree.reconstruct(lay, bad, t=t)
    # Beyond any instrument: an output of 1e308 m/s², steps between samples of 1e-300·dt.
    bad[7, 2] = 1e308
    with pytest.raises(ValueError, match=r"data row 7 .*output 3 of the sample at t = .* is 1e308: .*beyond"):
        gyrofree.reconstruct(lay, bad, t=t)
    with pytest.raises(ValueError, match=r"data row 1 .*the step of .* is outside \[1e-9, 1e9\] s"):
        gyrofree.reconstruct(lay, y, t=t * 1e-300)
    t2 = t.copy()
    t2[5] = t2[4]
    with pytest.raises(ValueError, match=r"data row 5 .*does not follow the previous sample time"):
        gyrofree.reconstruct(lay, y, t=t2)
    with pytest.raises(ValueError, match="11 columns, expected 12"):
        gyrofree.reconstruct(lay, y[:, :11], t=t)
    with pytest.raises(ValueError, match="t has 3 entries"):
        gyrofree.reconstruct(lay, y, t=t[:3])
    with pytest.raises(ValueError, match=r"sample times t \(s\) or the sample interval dt"):
        gyrofree.reconstruct(lay, y)
    with pytest.raises(ValueError, match="not both"):
        gyrofree.reconstruct(lay, y, t=t, dt=0.1)
    with pytest.raises(ValueError, match="initial_rate has 2 entries"):
        gyrofree.reconstruct(lay, y, t=t, initial_rate=[1, 2])
    with pytest.raises(ValueError, match="not an array of numbers"):
        gyrofree.reconstruct(lay, [["a"] * 12], dt=1.0)
    # A layout the solver cannot serve: 9 sensors for the linear solver.
    nine = gyrofree.Layout(lay.positions[:9], lay.directions[:9])
    with pytest.raises(ValueError, match="the layout cannot be served by solver 'linear'"):
        gyrofree.reconstruct(nine, y[:, :9], t=t, solver="linear")


def long_record(n):
    pos, d = random_layout(12, seed=9)
    lay = gyrofree.Layout(pos, d)
    i = np.arange(n)
    w = np.column_stack([np.sin(1e-3 * i), np.cos(1e-3 * i), 0.5 + 0 * i])
    z = np.zeros((n, 3))
    y = np.array([lay.outputs(z[k], z[k], w[k]) for k in range(0, n, max(1, n // 64))])
    y = np.repeat(y, int(np.ceil(n / len(y))), axis=0)[:n]
    return lay, y


def test_gil_is_released_during_reconstruct():
    lay, y = long_record(200_000)
    done = threading.Event()
    result = {}

    def work():
        start = time.perf_counter()
        result["out"] = gyrofree.reconstruct(lay, y, dt=1e-3, solver="linear")
        result["seconds"] = time.perf_counter() - start
        done.set()

    worker = threading.Thread(target=work)
    worker.start()
    ticks = 0
    while not done.is_set():
        ticks += 1
        time.sleep(0)
    worker.join()
    assert result["out"]["ang_rate"].shape == (200_000, 3)
    # With the GIL held for the whole call this thread could not run at all during it.
    assert ticks > 100, (ticks, result["seconds"])


def test_ctrl_c_interrupts_a_long_reconstruct():
    lay, y = long_record(3_000_000)
    # A process started in the background by a non-interactive shell inherits SIGINT
    # ignored, and Python then installs no KeyboardInterrupt handler: install it here, as an
    # interactive session has it, so that the test does not depend on how it was started.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    timer = threading.Timer(0.3, lambda: os.kill(os.getpid(), signal.SIGINT))
    start = time.perf_counter()
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            gyrofree.reconstruct(lay, y, dt=1e-3, solver="auto")
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
    elapsed = time.perf_counter() - start
    # 3 M samples take far longer than this; the interrupt is seen within one chunk.
    assert elapsed < 5.0


def test_a_layout_with_clocks_is_refused_unless_they_are_ignored(tmp_path, cli):
    """A layout with the units' sampling clocks (as calibrate-array writes it): the CLI tracks
    the units' offsets there, this function does not, so it refuses the layout rather than
    differ from the CLI without a word; with ignore_clocks=True it is `reconstruct
    --no-clocks`, bit for bit. The in-repo excerpt of the real recording, with clocks added."""
    from conftest import REPO

    excerpt = REPO / "crates" / "arrays" / "tests" / "data" / "exp_1_excerpt.bin"
    r = cli("import", "mimu4444bt", excerpt, "--out", tmp_path / "imp")
    assert r.returncode == 0, r.stderr
    lines = (tmp_path / "imp" / "layout.csv").read_text().splitlines()
    header = lines[0].split(",")
    unit = header.index("unit")
    units = sorted({l.split(",")[unit] for l in lines[1:]})
    rows = [lines[0] + ",clock_period,clock_beat,clock_phase"]
    for l in lines[1:]:
        u = units.index(l.split(",")[unit])
        rows.append(l + f",0.001,{0.01 * (u - 3.5)},{0.1 * u}")
    clocked = tmp_path / "clocked.csv"
    clocked.write_text("\n".join(rows) + "\n")
    lay = gyrofree.Layout.from_csv(clocked)
    t, data = data_of(lay, tmp_path / "imp" / "data.csv")
    with pytest.raises(ValueError, match="sampling clocks.*ignore_clocks=True"):
        gyrofree.reconstruct(lay, data, t=t)
    got = gyrofree.reconstruct(lay, data, t=t, ignore_clocks=True)
    out = tmp_path / "m.csv"
    r = cli("reconstruct", "--layout", clocked, "--data", tmp_path / "imp" / "data.csv",
            "--no-clocks", "-o", out, "--quiet")
    assert r.returncode == 0, r.stderr
    ref = motion_of(read_csv(out))
    np.testing.assert_array_equal(got["ang_rate"], ref["ang_rate"])
    np.testing.assert_array_equal(got["ang_accel"], ref["ang_accel"])
    # The CLI without --no-clocks is the timing-aware reconstruction: another result.
    r = cli("reconstruct", "--layout", clocked, "--data", tmp_path / "imp" / "data.csv",
            "-o", tmp_path / "timed.csv", "--quiet")
    assert r.returncode == 0, r.stderr
    assert "timing-aware" in r.stderr
    timed = motion_of(read_csv(tmp_path / "timed.csv"))
    assert not np.array_equal(timed["ang_rate"], ref["ang_rate"])
