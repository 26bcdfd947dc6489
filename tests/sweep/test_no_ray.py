"""The core never imports Ray: training, evaluation and the score run without it."""

from __future__ import annotations

import os
import subprocess
import sys

from tests.sweep.conftest import SETS


def test_advtrain_does_not_import_ray(tmp_path):
    code = (
        "import sys\n"
        "import adversarial, adversarial.cli, adversarial.score\n"
        "from adversarial.registry import register\n"
        "from tests.adversarial.toy import DoubleIntegrator\n"
        "register('toy', DoubleIntegrator)\n"
        "status = adversarial.cli.train_main(sys.argv[1:])\n"
        "assert status == 0, status\n"
        "for name in ('ray', 'optuna'):\n"
        "    assert name not in sys.modules, f'advtrain imported {name}'\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONSTARTUP"}
    args = ["--plugin", "toy", "--no-progress", *SETS, "--out", str(tmp_path / "run")]
    proc = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                          env=env)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "run" / "score.json").is_file()
