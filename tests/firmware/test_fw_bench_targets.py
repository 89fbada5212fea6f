"""The issue's targets, measured in emulated cycles (deterministic, no wall time):
ISR median <= 300 cycles, <= 25 % CPU at the synthesis rate, and >= 20x fewer
cycles per field update than the float sin/cos reference built beside it."""
import importlib.util
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "bench" / "firmware" / "run_bench.py"


@pytest.fixture(scope="module")
def bench(fw_build):
    if not (fw_build / "avr" / "float_ref.elf").is_file():
        pytest.skip("float reference not built (needs arduino-core-avr)")
    spec = importlib.util.spec_from_file_location("ubot_fw_bench", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_isr_and_float_targets(bench, fw_build):
    fx = bench.measure_fixed(fw_build, reps=2)
    fl = bench.measure_float(fw_build)
    assert fx["isr_count"] > 1000
    assert fx["isr_cycles_median"] <= 300
    assert fx["cpu_share"] <= 0.25
    assert fl["update_count"] > 10
    assert fl["update_cycles_median"] / fx["isr_cycles_median"] >= 20
    # a command takes effect at the next synthesis ticks, not the next loop pass
    assert max(fx["latency_change_us"]) < 2000
    assert fx["flash_bytes"] < 256 * 1024 and fx["ram_bytes"] < 8 * 1024
