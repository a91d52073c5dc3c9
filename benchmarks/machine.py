"""What machine a benchmark ran on (CPU model, cores, load, memory, versions), and progress."""

from __future__ import annotations

import os
import platform
import sys


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_info() -> dict:
    """CPU model, logical cores (and those this process may use), load averages, memory."""
    from shearzone_graph.sizing import GiB, available_memory, machine_memory

    info = {"cpu": cpu_model(), "cores": os.cpu_count(),
            "cores_usable": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
            else os.cpu_count(),
            "load_average": [round(x, 2) for x in os.getloadavg()],
            "memory_GiB": round(machine_memory() / GiB, 1),
            "available_GiB": round(available_memory() / GiB, 1),
            "python": platform.python_version(), "platform": platform.platform()}
    # the installed versions, read from the packages' metadata: importing numba to ask it
    # would cost a run that does not use it half a second
    from importlib.metadata import PackageNotFoundError, version

    for name in ("numpy", "scipy", "numba"):
        try:
            info[name] = version(name)
        except PackageNotFoundError:
            info[name] = None
    from shearzone_graph._version import __version__
    info["shearzone_graph"] = __version__
    return info


def finish(info: dict) -> dict:
    """Record the load at the end of the run in ``info`` (and return it)."""
    info["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
    return info


def describe(info: dict) -> str:
    """One line: ``cpu, N cores, load a/b/c (1/5/15 min), M GiB``."""
    la = "/".join(f"{x:.2f}" for x in info["load_average"])
    return (f"{info['cpu']}, {info['cores']} cores, load {la} (1/5/15 min), "
            f"{info['memory_GiB']} GiB")


def progress(prog: str, text: str) -> None:
    """A progress line on stderr, only when stderr is a terminal (the results go to stdout)."""
    if sys.stderr.isatty():
        print(f"{prog}: {text}", file=sys.stderr, flush=True)


def scene_or_error(flag: str, **fields):
    """``Scene(**fields)`` that this machine can hold (a benchmark builds its graph), or the
    scene's or the sizing's message as a one-line user error naming ``flag``."""
    from shearzone_graph import Scene
    from shearzone_graph.cli.kit import InputError
    from shearzone_graph.sizing import refuse_if_too_large

    try:
        scene = Scene(**fields)
        refuse_if_too_large(scene)
        return scene
    except ValueError as exc:
        raise InputError(f"{flag}: {exc}") from None


def add_scene(ap, **defaults) -> None:
    """The scene flags of ``shearzone run`` (one per scene field) on a benchmark's parser,
    with the benchmark's own ``defaults`` (``split_radius=1200, fill_height=900``)."""
    from shearzone_graph.scene import add_scene_arguments

    add_scene_arguments(ap.add_argument_group("scene"))
    ap.set_defaults(**defaults)


def start(args):
    """The common start of a timed run: ``(output folder or None, scene, machine info)``.

    The output folder is checked before any work; the scene comes from the scene flags
    (:func:`add_scene`), a bad value named by its flag; the machine line is printed.
    """
    from shearzone_graph.cli.kit import writable_folder
    from shearzone_graph.scene import SCENE_FIELDS, scene_arguments

    out = writable_folder(args.out, "--out") if args.out is not None else None
    given = {k: v for k, v in scene_arguments(args).items() if v is not None}
    try:
        from shearzone_graph import Scene

        Scene(**given)
        flag = "--split-radius/--fill-height"     # a scene too large for this machine
    except ValueError as exc:
        flag = next((f.flag for f in SCENE_FIELDS if str(exc).startswith(f.name)),
                    "/".join(f.flag for f in SCENE_FIELDS if f.name in given))
    scene = scene_or_error(flag, **given)
    info = machine_info()
    print(f"machine: {describe(info)}", flush=True)
    return out, scene, info
