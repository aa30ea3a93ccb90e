"""One BLAS thread per process (cmpx/blas.py), and the user's own choice kept."""

from threadpoolctl import threadpool_info

from cmpx.blas import THREAD_VARIABLES, one_blas_thread


def test_every_blas_runs_one_thread():
    # conftest applied it, as cmpx.cli.main does
    blas = [lib for lib in threadpool_info() if lib["user_api"] == "blas"]
    assert blas, "numpy's BLAS is not visible to threadpoolctl"
    assert all(lib["num_threads"] == 1 for lib in blas)


def test_a_count_the_user_chose_is_left_alone(monkeypatch):
    for name in THREAD_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    assert one_blas_thread()
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "2")
    assert not one_blas_thread()
