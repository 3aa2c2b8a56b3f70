import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("D2RL_THREADS", "1")

import pytest  # noqa: E402
import torch  # noqa: E402

torch.set_num_threads(1)


@pytest.fixture
def tmp_uri(tmp_path):
    return f"sqlite:///{tmp_path / 'mlflow.db'}"
