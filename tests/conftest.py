"""Test settings: one thread per library (the other core may be busy), caches inside the run folder."""

import os
import tempfile

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_HOME", os.path.join(tempfile.gettempdir(), "opt2vla-test-hf"))

import torch  # noqa: E402

import opt2vla  # noqa: E402,F401  (chooses the OpenGL backend before mujoco is imported)

torch.set_num_threads(1)

from tests.storage.seaweed import s3_server  # noqa: E402,F401  (one SeaweedFS for the whole session)
