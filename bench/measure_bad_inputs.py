"""Rerun the bad-input and interruption probe of the fresh-machine issue through the real workflow and CLI.

    python bench/measure_bad_inputs.py [--out bench/results]

Each case runs in a scratch copy of this checkout (the toy scene, tests/fast.yaml's short
settings): the damage is made, the command a user would type is run, and the one line it
printed (or what it left behind) is recorded. Writes ``bad_inputs.md`` and ``bad_inputs.json``
naming the commit, the command and the machine.
"""

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
CONFIGS = ("config.yaml", "tests/fast.yaml")

sys.path.insert(0, str(REPO))
from tests.test_workflow import checkout  # noqa: E402  (a copy of the workflow in a scratch folder)
from wildsmoke.io.provenance import measurement_origin  # noqa: E402


def snakemake(root: Path, *args: str, configs=CONFIGS, wait=True):
    command = [sys.executable, "-m", "snakemake", "--cores", "2", *args, "--configfile", *configs]
    env = dict(os.environ, PYTHONPATH=str(root))
    if not wait:
        return subprocess.Popen(command, cwd=root, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    result = subprocess.run(command, cwd=root, env=env, capture_output=True, text=True)
    return result.returncode, result.stdout + result.stderr


def scene_file(root: Path, name: str, **entry) -> str:
    base = {
        "video": "data/toy/video.mp4",
        "reference_mask": "data/toy/reference_mask.png",
        "smoke": "light",
        "frames": {"total": 32, "train": 28},
    }
    base.update(entry)
    for key in [k for k, v in base.items() if v is None]:
        del base[key]
    path = root / f"{name}.yaml"
    path.write_text(json.dumps({"scenes": {name: base}}))
    return str(path)


def case_configs(root: Path, name: str, target: str, **entry) -> dict:
    code, output = snakemake(root, target, configs=(*CONFIGS, scene_file(root, name, **entry)))
    lines = [line.strip() for line in output.splitlines() if line.strip().startswith(("wildsmoke", "config:"))]
    return {"exit": code, "message": lines[0] if lines else output.strip().splitlines()[-1]}


def stage_pids(root: Path, stage: str) -> list[int]:
    found = []
    for entry in filter(str.isdigit, os.listdir("/proc")):
        try:
            command = Path(f"/proc/{entry}/cmdline").read_text()
        except OSError:
            continue
        if f"{stage}.py" in command and str(root) in command:
            found.append(int(entry))
    return found


def run_cases(scratch: Path) -> list[dict]:
    root = checkout(scratch / "toy")
    code, output = snakemake(root, "results/toy/smoke.h5")
    assert code == 0, output[-3000:]
    cases = []

    # an intermediate .h5 truncated after a good run
    masks = root / "results/toy/masks.h5"
    kept = {p: p.stat().st_mtime_ns for p in (root / "results/toy").rglob("*") if p.is_file() and p != masks}
    original = masks.read_bytes()
    masks.write_bytes(original[: len(original) // 2])
    code, output = snakemake(root, "results/toy/smoke.h5")
    line = next(entry for entry in output.splitlines() if entry.startswith("wildsmoke: error:"))
    intact = all(p.exists() and p.stat().st_mtime_ns == t for p, t in kept.items())
    code2, _ = snakemake(root, "results/toy/smoke.h5", "--forcerun", "masks")
    cases.append(
        {
            "case": "an intermediate .h5 truncated after a good run",
            "message": line,
            "detail": f"exit {code}; every other result kept: {intact}; --forcerun masks rebuilt it: exit {code2}",
        }
    )

    # kill -9 of snakemake during dehaze
    workflow = snakemake(root, "results/toy/background.h5", "--forcerun", "dehaze", wait=False)
    deadline = time.monotonic() + 300
    while not (pids := stage_pids(root, "dehaze")) and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(2.0)
    workflow.send_signal(signal.SIGKILL)
    workflow.wait()
    killed_at = time.monotonic()
    while (
        any(
            Path(f"/proc/{p}").exists() and "Z" not in Path(f"/proc/{p}/stat").read_text().split(")")[-1][:3]
            for p in pids
            if Path(f"/proc/{p}").exists()
        )
        and time.monotonic() - killed_at < 30
    ):
        time.sleep(0.1)
    gone_after = time.monotonic() - killed_at
    temps = [str(p.relative_to(root)) for p in (root / "results").rglob(".*") if p.is_file()]
    snakemake(root, "results/toy/background.h5", "--unlock")
    code, _ = snakemake(root, "results/toy/background.h5", "--rerun-incomplete")
    log_line = [entry for entry in (root / "logs/toy/dehaze.log").read_text().splitlines() if "has ended" in entry]
    cases.append(
        {
            "case": "kill -9 of snakemake during dehaze",
            "message": f"script gone {gone_after:.1f} s after the kill; temp files left: {temps or 'none'}; "
            f"--unlock then --rerun-incomplete: exit {code}",
            "detail": (log_line[0].split(" ", 2)[-1] if log_line else ""),
        }
    )

    # a kill during an output's write: a stale temp file
    stale = root / "results/toy/.smoke.h5.abc123.tmp"
    stale.write_bytes(b"half")
    code, _ = snakemake(root, "results/toy/smoke.h5", "--forcerun", "extract")
    cases.append(
        {
            "case": "a stale .NAME.*.tmp beside an output",
            "message": f"removed by the next run of its rule: {not stale.exists()}",
            "detail": next(
                (
                    entry.split(" ", 2)[-1]
                    for entry in (root / "logs/toy/extract.log").read_text().splitlines()
                    if "interrupted run" in entry
                ),
                "",
            ),
        }
    )

    # dust3r.npz all-NaN pts3d / conf, partly invalid, a text file
    with np.load(root / "data/toy/dust3r.npz") as npz:
        arrays = dict(npz)
    bad = root / "bad"
    bad.mkdir()
    for name in ("pts3d", "conf"):
        broken = dict(arrays, **{name: np.full_like(arrays[name], np.nan)})
        np.savez(bad / f"nan_{name}.npz", **broken)
        result = case_configs(root, f"nan_{name}", f"results/nan_{name}/masks.h5", dust3r=f"bad/nan_{name}.npz")
        cases.append({"case": f"dust3r.npz with all-NaN {name}", **result})
    partial = dict(arrays)
    partial["pts3d"] = arrays["pts3d"].copy()
    partial["pts3d"][:, : arrays["pts3d"].shape[1] // 10] = np.nan
    np.savez(bad / "partial.npz", **partial)
    result = case_configs(root, "partial", "results/partial/masks.h5", dust3r="bad/partial.npz")
    used = [
        entry.split(" ", 3)[-1] for entry in (root / "logs/partial/masks.log").read_text().splitlines() if "finite at" in entry
    ]
    cases.append(
        {"case": "dust3r.npz with a tenth of pts3d NaN", "message": used[0] if used else "", "detail": f"exit {result['exit']}"}
    )
    (bad / "text.npz").write_text("not an archive\n")
    cases.append(
        {"case": "a text file named dust3r.npz", **case_configs(root, "text", "results/text/masks.h5", dust3r="bad/text.npz")}
    )

    # box and reference_mask: both, neither; an all-white mask; a box outside a downscaled video
    cases.append(
        {
            "case": "a scene with both box and reference_mask",
            **case_configs(root, "both", "results/both/frames.h5", box=[10, 10, 50, 50]),
        }
    )
    cases.append(
        {"case": "a scene with neither", **case_configs(root, "neither", "results/neither/frames.h5", reference_mask=None)}
    )
    cv2.imwrite(str(bad / "white.png"), np.full((96, 96), 255, np.uint8))
    cases.append(
        {
            "case": "an all-white reference mask",
            **case_configs(root, "white", "results/white/reference_mask.png", reference_mask="bad/white.png"),
        }
    )
    frames = np.zeros((32, 540, 960, 3), np.uint8)
    frames[:, 200:400, 400:600] = 200
    writer = cv2.VideoWriter(str(bad / "large.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 24, (960, 540))
    for frame in frames:
        writer.write(frame)
    writer.release()
    for box in ([1000, 100, 1100, 300], [900, 100, 1000, 300]):
        cases.append(
            {
                "case": f"a box {box} outside or across the edge of a downscaled video (960x540 source)",
                **case_configs(
                    root,
                    f"box{box[0]}",
                    f"results/box{box[0]}/reference_mask.png",
                    video="bad/large.mp4",
                    reference_mask=None,
                    box=box,
                ),
            }
        )

    # wildsmoke inspect on bad files
    (bad / "text.h5").write_text("not hdf5\n")
    truncated = bad / "truncated.h5"
    truncated.write_bytes((root / "results/toy/frames.h5").read_bytes()[:5000])
    (bad / "bad.json").write_text('{"metrics": {"psnr": 1,}}')
    for name in ("text.h5", "truncated.h5", "bad.json"):
        result = subprocess.run(
            [sys.executable, "-m", "wildsmoke.cli", "inspect", str(bad / name)],
            cwd=root,
            env=dict(os.environ, PYTHONPATH=str(root)),
            capture_output=True,
            text=True,
        )
        cases.append(
            {
                "case": f"wildsmoke inspect on {name}",
                "exit": result.returncode,
                "message": result.stderr.strip().replace(str(bad) + "/", "bad/"),
            }
        )
    return cases


def inspect_memory(scratch: Path) -> dict:
    """Peak traced memory of ``wildsmoke inspect`` on a frames.h5 of 400 MB of float32 (270 frames)."""
    sys.path.insert(0, str(REPO))
    from wildsmoke.cli import inspect
    from wildsmoke.io.h5 import write_h5

    path = scratch / "frames.h5"
    frames = np.random.default_rng(0).random((270, 360, 360, 3), dtype=np.float32) * 0.5
    write_h5(path, {"frames": frames}, {"stage": "ingest"})
    size = frames.nbytes
    del frames
    tracemalloc.start()
    inspect(path)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return {"dataset_mb": size / 2**20, "peak_mb": peak / 2**20}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO / "bench" / "results")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        cases = run_cases(Path(scratch))
        memory = inspect_memory(Path(scratch))
    origin = measurement_origin(REPO)
    header = {
        "commit": origin["commit"],
        "command": "python bench/measure_bad_inputs.py",
        "machine": origin["machine"],
        "date": origin["date"],
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bad_inputs.json").write_text(json.dumps({**header, "cases": cases, "inspect_memory": memory}, indent=1))
    lines = [
        "# Bad inputs and interruptions, rerun",
        "",
        *(f"- {k}: {v}" for k, v in header.items()),
        "",
        "| case | what the user sees now |",
        "|---|---|",
    ]
    for case in cases:
        text = case["message"] + (f" ({case['detail']})" if case.get("detail") else "")
        lines.append(f"| {case['case']} | {text.replace('|', '/')} |")
    lines.append(
        f"| wildsmoke inspect on a {memory['dataset_mb']:.0f} MB frames.h5 | peak traced memory {memory['peak_mb']:.1f} MB |"
    )
    (args.out / "bad_inputs.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
