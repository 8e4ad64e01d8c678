"""veil.torch throughput on whatever device torch sees, against the memory-bandwidth limit.

Times ``veil.torch.Fog``, ``veil.torch.Underwater`` and ``veil.torch.medium`` with a per-pixel
depth map on batches of RGB images — forward, and forward + backward (gradients for the image,
and for β with ``medium``) — in float32 and bfloat16, with kornia's ``RandomRain`` and
``RandomPlasmaBrightness`` timed in the same run as cost references when kornia is installed
(kornia has no fog). For each case: images/s, ms per batch, the peak device memory, and the
roofline ratio: the bytes an ideal renderer must move per image (read the image and the depth,
write the result) times the achieved images/s, over the device bandwidth measured here by a
large device-to-device copy.

Usage::

    python benchmarks/bench_gpu.py                       # CUDA if torch sees it, else CPU
    python benchmarks/bench_gpu.py --device cuda --out gpu.json --md gpu.md
    python benchmarks/bench_gpu.py --quick               # a smoke run (tiny images)

Defaults: 1920×1080, batches 8 and 32 on CUDA; 160×90, batches 8 and 32 on the CPU (a
machine without a GPU checks that the script runs, its figures say nothing about a GPU).
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

import torch

import veil
import veil.torch as vt
from veil import media


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def bandwidth(device: torch.device, nbytes: int) -> float:
    """Device memory bandwidth (bytes/s) from a copy of ``nbytes`` (read + write counted)."""
    n = nbytes // 4
    a = torch.empty(n, dtype=torch.float32, device=device).uniform_()
    b = torch.empty_like(a)
    b.copy_(a)
    _sync(device)
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        b.copy_(a)
        _sync(device)
        times.append(time.perf_counter() - t0)
    return 2 * n * 4 / min(times)


def _peak_reset(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.empty_cache()
        torch.cuda.reset_peak_memory_stats(device)


def _peak(device: torch.device) -> float:
    """Peak memory in MB: allocated on CUDA, the process's max RSS on the CPU."""
    if device.type == "cuda":
        return torch.cuda.max_memory_allocated(device) / 1e6
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3


def timeit(step: Callable[[], Any], device: torch.device, repeat: int,
           warmup: int) -> list[float]:
    for _ in range(warmup):
        step()
    _sync(device)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        step()
        _sync(device)
        times.append(time.perf_counter() - t0)
    return times


def ideal_bytes(h: int, w: int, dtype: torch.dtype, depth: bool) -> int:
    """Bytes an ideal renderer moves per image: read image (+ depth), write the result."""
    item = torch.finfo(dtype).bits // 8
    return (3 * h * w * item) * 2 + (h * w * 4 if depth else 0)


def cases(device: torch.device, h: int, w: int, batch: int, dtype: torch.dtype,
          kornia: Any) -> list[tuple[str, str, Callable[[], Any], bool]]:
    """(name, mode, step, uses a depth map) for one batch size and dtype."""
    gen = torch.Generator(device="cpu").manual_seed(0)
    images = torch.rand(batch, 3, h, w, generator=gen).to(device, dtype)
    rows = torch.linspace(5.0, 400.0, h, device=device)[:, None].expand(h, w)
    depth = (rows + torch.rand(h, w, generator=gen).to(device) * 10.0)
    depth = depth.expand(batch, h, w).contiguous()
    fog = media.atmosphere("fog", visibility=120.0)
    kw = vt.from_media([fog] * batch, images)
    fog_t = vt.Fog(p=1.0, seed=0)
    water_t = vt.Underwater(p=1.0, seed=0, distance=5.0)

    def fwd(fn: Callable[[torch.Tensor], torch.Tensor]) -> Callable[[], Any]:
        def step() -> Any:
            with torch.no_grad():
                return fn(images)
        return step

    def fwd_bwd(fn: Callable[[torch.Tensor], torch.Tensor],
                extra: tuple[torch.Tensor, ...] = ()) -> Callable[[], Any]:
        def step() -> Any:
            x = images.detach().requires_grad_()
            for t in extra:
                t.grad = None
            out = fn(x)
            out.float().sum().backward()
            return x.grad
        return step

    beta = kw["beta"].detach().clone().requires_grad_()
    kw_grad = {**kw, "beta": beta}

    def med(x: torch.Tensor, k: dict[str, Any] = kw) -> torch.Tensor:
        return vt.medium(x, depth, layers=4, **k)

    out: list[tuple[str, str, Callable[[], Any], bool]] = [
        ("veil Fog (transform, road depth)", "forward", fwd(fog_t), False),
        ("veil Fog (transform, road depth)", "forward+backward", fwd_bwd(fog_t), False),
        ("veil Underwater (transform, 5 m)", "forward", fwd(water_t), False),
        ("veil Underwater (transform, 5 m)", "forward+backward", fwd_bwd(water_t), False),
        ("veil medium (fog, depth map, 4 layers)", "forward", fwd(med), True),
        ("veil medium (fog, depth map, 4 layers)", "forward+backward",
         fwd_bwd(lambda x: med(x, kw_grad), (beta,)), True),
    ]
    if kornia is not None and dtype == torch.float32:
        rain = kornia.augmentation.RandomRain(p=1.0)
        plasma = kornia.augmentation.RandomPlasmaBrightness(p=1.0)
        out += [("kornia RandomRain (reference)", "forward", fwd(rain), False),
                ("kornia RandomPlasmaBrightness (reference)", "forward", fwd(plasma), False)]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default=None, help="cuda, cpu, ... (default: cuda if seen)")
    ap.add_argument("--size", default=None, help="WxH (default 1920x1080 on CUDA, 160x90 CPU)")
    ap.add_argument("--batches", default="8,32")
    ap.add_argument("--dtypes", default="float32,bfloat16")
    ap.add_argument("--repeat", type=int, default=None, help="timed batches per case")
    ap.add_argument("--quick", action="store_true", help="tiny images, 1 timed batch")
    ap.add_argument("--out", type=Path, default=None, help="write the results as JSON")
    ap.add_argument("--md", type=Path, default=None, help="write the markdown table")
    args = ap.parse_args()

    device = torch.device(args.device or ("cuda" if torch.cuda.is_available() else "cpu"))
    cuda = device.type == "cuda"
    size = args.size or ("64x36" if args.quick else ("1920x1080" if cuda else "160x90"))
    w, h = (int(v) for v in size.lower().split("x"))
    batches = [int(b) for b in args.batches.split(",")]
    dtypes = [getattr(torch, d) for d in args.dtypes.split(",")]
    repeat = args.repeat or (1 if args.quick else (10 if cuda else 2))
    warmup = 1 if args.quick else 2
    try:
        import kornia
    except ImportError:
        kornia = None
    bw = bandwidth(device, (1 << 30) if cuda else (1 << 26))
    name = torch.cuda.get_device_name(device) if cuda else platform.processor() or "cpu"
    header = {
        "device": f"{device} ({name})", "torch": torch.__version__, "veil": veil.__version__,
        "kornia": getattr(kornia, "__version__", None), "image": f"{w}x{h} RGB",
        "copy_bandwidth_GBps": bw / 1e9, "python": platform.python_version(),
        "measured": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
    }
    print(json.dumps(header), flush=True)
    results = []
    for dtype in dtypes:
        for batch in batches:
            for label, mode, step, uses_depth in cases(device, h, w, batch, dtype, kornia):
                _peak_reset(device)
                try:
                    times = timeit(step, device, repeat, warmup)
                except Exception as exc:
                    results.append({"case": label, "mode": mode, "batch": batch,
                                    "dtype": str(dtype).replace("torch.", ""),
                                    "error": f"{type(exc).__name__}: {exc}"})
                    print(json.dumps(results[-1]), flush=True)
                    continue
                sec = statistics.median(times)
                ips = batch / sec
                moved = ideal_bytes(h, w, dtype, uses_depth)
                results.append({
                    "case": label, "mode": mode, "batch": batch,
                    "dtype": str(dtype).replace("torch.", ""), "images_per_s": ips,
                    "ms_per_batch": sec * 1e3, "peak_MB": _peak(device),
                    "ideal_MB_per_image": moved / 1e6,
                    "bandwidth_limit_images_per_s": bw / moved,
                    "fraction_of_bandwidth_limit": ips * moved / bw,
                })
                print(json.dumps(results[-1]), flush=True)
    table = [f"Measured {header['measured']} on {header['device']}, torch {header['torch']}, "
             f"{header['image']}; copy bandwidth {bw / 1e9:.0f} GB/s.", "",
             "| case | mode | dtype | batch | images/s | ms/batch | peak MB | "
             "ideal MB/image | fraction of the bandwidth limit |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        if "error" in r:
            table.append(f"| {r['case']} | {r['mode']} | {r['dtype']} | {r['batch']} | "
                         f"failed: {r['error'][:60]} | | | | |")
            continue
        table.append(f"| {r['case']} | {r['mode']} | {r['dtype']} | {r['batch']} | "
                     f"{r['images_per_s']:.3g} | {r['ms_per_batch']:.4g} | "
                     f"{r['peak_MB']:.0f} | {r['ideal_MB_per_image']:.1f} | "
                     f"{r['fraction_of_bandwidth_limit']:.2e} |")
    text = "\n".join(table)
    print(text)
    if args.out:
        args.out.write_text(json.dumps({"header": header, "results": results}, indent=1))
    if args.md:
        args.md.write_text(text + "\n")


if __name__ == "__main__":
    main()
