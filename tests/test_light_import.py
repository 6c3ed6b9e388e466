"""`import sar_pz` and `import sar_pz.sar_v0` stay light: no heavy ML libraries."""

import subprocess
import sys

HEAVY = ("torch", "chromadb", "langchain", "sentence_transformers", "stable_baselines3", "matplotlib", "PIL",
         "starlette", "uvicorn")


def test_imports_stay_light():
    code = ("import sys, sar_pz, sar_pz.sar_v0, sar_pz.scenarios, informants; import gymnasium as gym; "
            "e = gym.make('sar_pz/SAR-v0'); e.reset(seed=0); e.step(0); "
            "print(','.join(m for m in %r if m in sys.modules))" % (HEAVY,))
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip() == "", f"heavy modules imported: {res.stdout.strip()}"
