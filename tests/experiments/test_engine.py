import math

import dask
import pytest

from softtripod.errors import ConfigError, ParameterError
from softtripod.experiments.engine import Engine


@pytest.fixture(scope="module")
def engine():
    with Engine(workers=2) as running:
        yield running


def test_map_keeps_order_and_reraises(engine):
    assert engine.n_workers == 2
    # the workers run without the statistical profiler (WORKER_CONFIG)
    assert set(engine.client.run(dask.config.get, "distributed.worker.profile.enabled").values()) == {False}
    assert engine.map(math.sqrt, [16.0, 1.0, 9.0, 4.0]) == [4.0, 1.0, 3.0, 2.0]
    with pytest.raises(ValueError, match="math domain error"):
        engine.map(math.sqrt, [4.0, -1.0, 9.0])


def test_as_completed_records_failures_and_goes_on(engine):
    results = sorted(engine.as_completed(math.sqrt, [4.0, -1.0, 9.0]), key=lambda r: r.index)
    assert [r.index for r in results] == [0, 1, 2]
    assert results[0].value == 2.0 and results[2].value == 3.0
    assert results[1].value is None and results[1].error == "ValueError: math domain error"


def test_submit_and_wait_any(engine):
    futures = [engine.submit(math.hypot, 3.0, 4.0), engine.submit(math.hypot, 5.0, 12.0)]
    done, pending = engine.wait_any(futures)
    assert done and len(done) + len(pending) == 2
    assert sorted(f.result() for f in futures) == [5.0, 13.0]


def test_bad_arguments():
    with pytest.raises(ParameterError, match="'workers' parameter of Engine"):
        Engine(workers=0).__enter__()
    with pytest.raises(ParameterError, match="'scheduler' parameter of Engine"):
        Engine(scheduler="").__enter__()
    with pytest.raises(ConfigError, match="not running"):
        Engine().map(math.sqrt, [1.0])
