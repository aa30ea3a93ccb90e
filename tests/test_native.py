"""The native loop (cmpx/native/loop.c, run by MuJoCo as its control callback)
against the numpy loop of cmpx.execution: the same numbers up to rounding, on
every path the learner uses; and its failure handling and fallback."""

import ctypes
import ctypes.util
import dataclasses

import numpy as np
import pytest

from cmpx import native
from cmpx.config import default_conf
from cmpx.execution import LearningGains, execute
from cmpx.primitives import TorquePrimitive
from cmpx.sim import compile_scene
from cmpx.sim.batch import SceneBatch
from cmpx.tasks.peg_in_hole import hole_reference, impedance_gains

# Only a machine without a C compiler skips these; with one, a failed build fails.
pytestmark = pytest.mark.skipif(native._compiler() is None, reason="no C compiler")


def test_the_native_loop_builds_here():
    assert native.load() is not None, native.unavailable()

CONF = default_conf()
HOLES = np.asarray(CONF.task.holes)[[0, 6, 12]]


@pytest.fixture(scope="module")
def scene():
    model = compile_scene(CONF.robot, CONF.task)
    task = dataclasses.replace(CONF.task, t_approach=0.3, t_insert=0.2, t_hold=0.1)
    ref = hole_reference(task, HOLES, 0.001)[0]
    return model, ref, impedance_gains(CONF.controller)


def _tp(ref, B=3):
    return TorquePrimitive(batch_size=B, s_eps=float(ref.s[-1]), max_covariance=1.0)


def _noise(T, B, seed=3):
    rng = np.random.default_rng(seed)
    return 5e-5 * rng.standard_normal((T, B, 3)), 2e-3 * rng.standard_normal((T, B, 3))


PAPER_GAINS = LearningGains(20.0, 20.0)


def _both(scene, prepare=None, learning=PAPER_GAINS, noise=True, tp=True, stride=1):
    model, ref, gains = scene
    holes = HOLES
    out = {}
    for engine in ("numpy", "native"):
        torque = _tp(ref, len(holes)) if tp else None
        if prepare is not None:
            prepare(torque)
        ex = execute(SceneBatch(model, holes, nthread=1), ref, gains, torque,
                     learning if tp else None, log_stride=stride,
                     noise=_noise(ref.n_steps, len(holes)) if noise else None, engine=engine)
        out[engine] = (ex, torque)
    return out


def _agree(out, rtol=1e-9):
    (a, tp_a), (b, tp_b) = out["numpy"], out["native"]
    np.testing.assert_allclose(b.e_p, a.e_p, rtol=rtol)
    np.testing.assert_allclose(b.max_error, a.max_error, rtol=rtol)
    # exact though two computations: a count of steps at a torque limit, and in
    # these runs no torque comes within 20 % of its limit (|tau_u| / limit at most
    # 0.40 on the LWR, 0.79 on the Panda, measured), far beyond rounding's reach
    np.testing.assert_array_equal(b.saturated_steps, a.saturated_steps)
    for name in a.log:
        scale = max(1.0, float(np.abs(a.log[name]).max()))
        np.testing.assert_allclose(b.log[name], a.log[name], rtol=0, atol=1e-9 * scale,
                                   err_msg=name)
    if tp_a is not None:
        # scaled as the logs are: the peg's contact with the block's convex walls
        # is found iteratively, so rounding grows to ~1e-9 of the torques' size
        scale = max(1.0, float(np.abs(tp_a.weights).max()))
        np.testing.assert_allclose(tp_b.weights, tp_a.weights, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(tp_b.covariance, tp_a.covariance, rtol=1e-12)
    assert not a.failed.any() and not b.failed.any()


def test_the_native_loop_computes_what_the_numpy_loop_computes(scene):
    out = _both(scene)
    _agree(out)
    ex, tp = out["native"]
    assert np.abs(tp.weights).max() > 0.1  # it learned something
    assert ex.log["tau_f"].any()


def test_without_a_torque_primitive_and_noise(scene):
    _agree(_both(scene, tp=False, noise=False))


def test_a_covariance_that_differs_over_the_batch_takes_eq_14_step_by_step(scene):
    def prepare(tp):  # not uniform: gain_schedule() cannot run eq 14 ahead
        tp.covariance = np.random.default_rng(1).uniform(0.2, 1.0, tp.covariance.shape)
        tp.weights = 0.5
    out = _both(scene, prepare=prepare)
    _agree(out)
    assert not np.allclose(out["native"][1].covariance, 1.0)


def test_per_simulation_learning_gains(scene):
    gains = LearningGains(np.array([[5.0], [20.0], [40.0]]), np.array([[20.0], [5.0], [0.0]]))
    out = _both(scene, learning=gains, stride=7)
    _agree(out)
    # the gains reach the simulations they belong to: another order, other weights
    w = out["native"][1].weights
    assert not np.allclose(w[0], w[1])


def test_the_orientation_channel_of_the_feedback_error(scene):
    # per simulation: off (0, 0) though the batch takes the 6-row path, the
    # rule's (1.2, 1.2), and a larger pair
    gains = LearningGains(20.0, 20.0, np.array([[0.0], [1.2], [5.0]]),
                          np.array([[0.0], [1.2], [2.0]]))
    out = _both(scene, learning=gains)
    _agree(out)
    plain = _both(scene)["native"][1].weights
    w = out["native"][1].weights
    # zero gains: eq 15 as printed, up to the rounding of the longer sum
    np.testing.assert_allclose(w[0], plain[0], rtol=0, atol=1e-9 * np.abs(plain).max())
    # on: the orientation error changes what is learned
    for b in (1, 2):
        assert np.abs(w[b] - plain[b]).max() > 1e-3 * np.abs(plain[b]).max()


def test_results_are_bit_identical_at_any_thread_count_and_batch(scene):
    model, ref, gains = scene

    def run(holes, nthread):
        tp = _tp(ref, len(holes))
        r = ref.take([int(np.flatnonzero((HOLES == h).all(axis=1))[0]) for h in holes])
        ex = execute(SceneBatch(model, holes, nthread=nthread), r, gains, tp,
                     LearningGains(20.0, 20.0), engine="native")
        return ex, tp

    # One computation: each simulation's callback reads shared inputs and writes
    # its own slots (loop.c), so neither the threads nor the batch's other holes
    # enter its arithmetic; bit for bit is the claim.
    (one, tp1), (two, tp2) = run(HOLES, 1), run(HOLES, 2)
    (alone, tp_alone) = run(HOLES[2:], 1)
    for name in one.log:
        assert np.array_equal(one.log[name], two.log[name]), name
        assert np.array_equal(one.log[name][2:], alone.log[name]), name
    assert np.array_equal(tp1.weights, tp2.weights)
    assert np.array_equal(tp1.weights[2:], tp_alone.weights)


def test_a_non_finite_torque_fails_that_simulation_only(scene):
    model, ref, gains = scene
    tp = _tp(ref)
    tp.weights[1, :, 3] = np.nan
    sim = SceneBatch(model, HOLES, nthread=2)
    ex = execute(sim, ref, gains, tp, LearningGains(20.0, 20.0), engine="native")
    assert ex.failed.tolist() == [False, True, False]
    assert ex.reason[1] == "non-finite torque at step 0"
    clean = _tp(ref)
    ok = execute(SceneBatch(model, HOLES, nthread=1), ref, gains, clean,
                 LearningGains(20.0, 20.0), engine="native")
    # the same loop; the thread count and a failed neighbour are no input of theirs
    assert np.array_equal(ex.e_p[[0, 2]], ok.e_p[[0, 2]])
    # MuJoCo's callback slot is given back
    assert native._mjcb_control().value is None


def test_an_overridden_step_runs_the_numpy_loop(scene):
    model, ref, gains = scene
    calls = []

    class Recording(SceneBatch):
        def step(self, tau):
            calls.append(1)
            super().step(tau)

    execute(Recording(model, HOLES, nthread=1), ref, gains, engine="auto")
    assert len(calls) == ref.n_steps
    with pytest.raises(ValueError, match="native"):
        execute(Recording(model, HOLES, nthread=1), ref, gains, engine="native")
    with pytest.raises(ValueError, match="engine"):
        execute(SceneBatch(model, HOLES, nthread=1), ref, gains, engine="fortran")


def test_without_a_compiler_auto_falls_back_to_numpy(scene, tmp_path, monkeypatch, capsys):
    from cmpx import execution

    model, ref, gains = scene
    monkeypatch.setattr(native, "_state", {})
    monkeypatch.setattr(execution, "_warned", [])
    monkeypatch.setenv("CMPX_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("CC", "no-such-cc")
    monkeypatch.setenv("PATH", str(tmp_path))  # and no cc/gcc/clang either
    assert native.load() is None
    assert "no C compiler" in native.unavailable()
    ex = execute(SceneBatch(model, HOLES, nthread=1), ref, gains, engine="auto")
    assert not ex.failed.any()
    assert "numpy loop" in capsys.readouterr().err
    with pytest.raises(RuntimeError, match="unavailable"):
        execute(SceneBatch(model, HOLES, nthread=1), ref, gains, engine="native")
    assert not list(tmp_path.glob("*.so"))


@pytest.mark.slow
def test_the_library_is_built_once_into_the_cache(tmp_path, monkeypatch):
    monkeypatch.setattr(native, "_state", {})
    monkeypatch.setenv("CMPX_CACHE_DIR", str(tmp_path))
    assert native.load() is not None
    built = list(tmp_path.glob("loop-*.so"))
    assert len(built) == 1
    stamp = built[0].stat().st_mtime_ns
    monkeypatch.setattr(native, "_state", {})
    assert native.load() is not None
    assert built[0].stat().st_mtime_ns == stamp and len(list(tmp_path.iterdir())) == 1


@pytest.mark.slow
def test_engine_is_checked_at_start(cmpx):
    out = cmpx("learn", "engine=fortran")
    assert out.returncode == 2
    assert "engine" in out.stderr and len(out.stderr.strip().splitlines()) == 1


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # the numpy loop's NaN of that hole
def test_a_simulation_mujoco_resets_is_marked_and_the_others_go_on(scene):
    """Negative joint damping at one hole blows it up at once: MuJoCo resets it
    (which clears its userdata, so the callback stops controlling it); it is
    marked unstable at the same step as by the numpy loop, the others finish."""
    model, ref, gains = scene
    out = {}
    for engine in ("numpy", "native"):
        sim = SceneBatch(model, HOLES, nthread=2)
        sim.batch.expand("dof_damping")[1] = -1e4
        out[engine] = execute(sim, ref, gains, _tp(ref), PAPER_GAINS, engine=engine)
    native_run, numpy_run = out["native"], out["numpy"]
    assert native_run.failed.tolist() == [False, True, False]
    assert native_run.reason[1] == numpy_run.reason[1]
    assert "unstable at step 1 " in native_run.reason[1]
    np.testing.assert_allclose(native_run.e_p[[0, 2]], numpy_run.e_p[[0, 2]], rtol=1e-9)


# ------------------------------------------------ the struct, declared once in loop.c


def test_the_ctypes_struct_is_the_declaration_in_loop_c():
    fields = native.parse_struct(native.SOURCE.read_text())
    assert [f for f, _ in native.Loop._fields_] == [f for f, _ in fields]
    assert fields[0] == ("cookie", ctypes.c_double)
    assert dict(fields)["kp"]._length_ == native.NT == 6
    assert dict(fields)["tau_limit"]._length_ == native.NMAX == 16
    assert dict(fields)["log_qd"] is ctypes.c_void_p  # "double *log_q, *log_qd, ..."
    native.check_layout(native.load())  # and it is what the compiler laid out


def test_the_parser_reads_what_loop_c_uses_and_refuses_the_rest():
    src = """#define N 3
    typedef struct { /* a */ double a[N], b; const int32_t* p, *q; // c
      int64_t n; } s_t;"""
    fields = native.parse_struct(src, "s_t")
    assert [(f, t) for f, t in fields if f != "a"] == [
        ("b", ctypes.c_double), ("p", ctypes.c_void_p), ("q", ctypes.c_void_p),
        ("n", ctypes.c_int64)]
    assert dict(fields)["a"]._length_ == 3 and dict(fields)["a"]._type_ is ctypes.c_double
    for bad in ("typedef struct { float x; } s_t;", "typedef struct { double x[M]; } s_t;",
                "typedef struct { double (*f)(void); } s_t;", "struct s_t { double x; };"):
        with pytest.raises(ValueError, match="s_t"):
            native.parse_struct(bad, "s_t")


def test_a_misspelt_field_is_an_error_not_a_new_attribute():
    loop = native.Loop()
    loop.nsim = 3
    with pytest.raises(AttributeError, match="no field 'n_sim'"):
        loop.n_sim = 3


def _mirror(fields):
    return type("Mirror", (ctypes.Structure,), {"_fields_": fields})


@pytest.mark.parametrize("change", ["type", "order", "missing", "extra"])
def test_a_mirror_that_differs_from_the_library_is_refused(change):
    fields = list(native.Loop._fields_)
    k = [f for f, _ in fields].index("nsim")
    if change == "type":  # int32 -> double: sizes and every later offset move
        fields[k] = ("nsim", ctypes.c_double)
    elif change == "order":  # two int32 swapped: same size, sizeof cannot tell
        fields[k], fields[k + 1] = fields[k + 1], fields[k]
    elif change == "missing":
        fields = fields[:-1]
    else:
        fields = [*fields, ("spare", ctypes.c_void_p)]
    with pytest.raises(native.LayoutError, match="cmpx_loop"):
        native.check_layout(native.load(), _mirror(fields))


@pytest.mark.slow  # a build from scratch
def test_a_stale_mirror_of_a_changed_loop_c_is_not_loaded(tmp_path, monkeypatch):
    """loop.c's fields reordered, the Python side not regenerated: the
    library builds (every name exists) and is refused at load."""
    text = native.SOURCE.read_text()
    decl = "  int32_t learn;          /* update the TP online (eqs 13-15) */\n  int32_t has_cap;\n"
    assert decl in text
    (tmp_path / "loop.c").write_text(
        text.replace(decl, "  int32_t has_cap;\n  int32_t learn;\n"))
    monkeypatch.setattr(native, "SOURCE", tmp_path / "loop.c")
    monkeypatch.setattr(native, "_state", {})
    monkeypatch.setenv("CMPX_CACHE_DIR", str(tmp_path / "cache"))
    assert native.load() is None
    assert "'learn' at offset" in native.unavailable()
    assert len(list((tmp_path / "cache").glob("loop-*.so"))) == 1  # built, then refused


def test_a_library_without_the_layout_table_is_refused():
    libm = ctypes.CDLL(ctypes.util.find_library("m") or "libm.so.6")
    with pytest.raises(native.LayoutError, match="no layout table"):
        native.check_layout(libm)
