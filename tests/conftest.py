import os
import sys
import threading

sys.path.insert(0, os.path.dirname(__file__))

import matplotlib  # noqa: E402
import pytest  # noqa: E402

matplotlib.use("Agg")


@pytest.fixture
def compressing():
    """Starts ``sample.compress(**stop)`` in a worker thread and returns the thread once it has
    started (joined at the test's end, so no compression outlives its test)."""
    workers: list[threading.Thread] = []

    def start(sample, **stop) -> threading.Thread:
        started = threading.Event()

        def compress():
            started.set()
            sample.compress(**stop)

        worker = threading.Thread(target=compress)
        worker.start()
        started.wait()
        workers.append(worker)
        return worker

    yield start
    for worker in workers:
        worker.join()
