"""The processor a regression pin belongs to (``processor_key``).

The last bits of a run depend on the BLAS kernels OpenBLAS picks and on the instructions the
processor offers, which one model name does not fix: two machines that both call themselves
"AMD EPYC" ran the pinned default run in 128 and 129 steps. So a pin is kept under the model
name, family, model, stepping and a digest of the feature flags of /proc/cpuinfo, and a test
with no pin for the processor it runs on is skipped.
"""

import hashlib
import pathlib


def processor_key() -> str:
    """'AMD EPYC (family 25, model 1, stepping 1, flags 1a2b3c4d)', or 'unknown'."""
    path = pathlib.Path("/proc/cpuinfo")
    if not path.exists():
        return "unknown"
    info: dict[str, str] = {}
    for line in path.read_text().splitlines():
        if ":" in line:
            name, value = (part.strip() for part in line.split(":", 1))
            info.setdefault(name, value)
    if "model name" not in info:
        return "unknown"
    flags = hashlib.sha1(" ".join(sorted(info.get("flags", "").split())).encode()).hexdigest()
    return (
        f"{info['model name']} (family {info.get('cpu family')}, model {info.get('model')}, "
        f"stepping {info.get('stepping')}, flags {flags[:8]})"
    )
