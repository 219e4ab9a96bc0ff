"""Offscreen OpenGL for MuJoCo: choose the backend before `import mujoco`, then check it works.

    import lbcs_mujoco                 # its __init__ calls gl.configure_gl() first
    from lbcs_mujoco.physics import gl
    gl.check_rendering()               # raises RenderUnavailable (one line) if nothing renders

`configure_gl` only sets `MUJOCO_GL`; it never creates a GL context, so physics and `--no-video`
runs work whatever the machine has. It honours a `MUJOCO_GL` the user set; unset (or empty), it
picks `egl`, or `osmesa` when libEGL is missing and libOSMesa is present.

Things to trip on:
- MuJoCo reads `MUJOCO_GL` once, when `mujoco` is first imported, and raises RuntimeError at
  import for a value it does not know (`MUJOCO_GL=bogus`): then no physics would run either.
  So an unknown value is replaced by `disable` in this process (mujoco imports, cannot render)
  and remembered; `check_rendering` reports it, naming the value the user gave.
- PyOpenGL fixes its platform (`PYOPENGL_PLATFORM`) on first import, so one process can try one
  backend only; the other one is probed in a short subprocess, for the message only.
"""

from __future__ import annotations

import contextlib
import ctypes.util
import os
import subprocess
import sys
import tempfile
import warnings
from collections.abc import Iterator

BACKENDS = ("egl", "osmesa")  # what configure_gl chooses from, in order
_LABEL = {"egl": "EGL", "osmesa": "OSMesa", "glfw": "GLFW", "glx": "GLX"}
# Values mujoco 4.0's gl_context accepts on Linux (it lower-cases and strips first).
_MUJOCO_ACCEPTS = ("disable", "disabled", "off", "false", "0", "enable", "enabled", "on", "true",
                   "1", "glfw", "", "glx", "egl", "osmesa")
_LIBRARY = {"egl": "EGL", "osmesa": "OSMesa"}
_DISABLED = ("disable", "disabled", "off", "false", "0")
_PROBE_TIMEOUT_S = 60
_PROBE = """
import sys
try:
    import mujoco
    xml = '<mujoco><worldbody><geom size="1"/></worldbody></mujoco>'
    model = mujoco.MjModel.from_xml_string(xml)
    with mujoco.Renderer(model, 16, 16) as renderer:
        renderer.update_scene(mujoco.MjData(model))
        renderer.render()
except BaseException as err:
    print(f"{type(err).__name__}: {err}".replace("\\n", " "))
    sys.exit(1)
"""


class RenderUnavailable(RuntimeError):  # noqa: N818 - the name the issue asks for
    """No offscreen OpenGL context could be made; the message is one line for the console."""

    def __init__(self, mujoco_gl: str, reasons: dict[str, str]) -> None:
        self.mujoco_gl = mujoco_gl
        self.reasons = reasons  # backend label -> why it did not work
        parts = "; ".join(f"{label} {why}" for label, why in reasons.items())
        super().__init__(_one_line(f"offscreen rendering unavailable (MUJOCO_GL={mujoco_gl}): "
                                   f"{parts}", limit=1000))


_state: dict[str, str | None] = {"requested": None, "chosen": None, "checked": None}


def configure_gl() -> str:
    """Set `MUJOCO_GL` for this process (before mujoco is imported); returns the value set.

    Idempotent: a second call keeps what the first decided.
    """
    if _state["chosen"] is not None:
        return os.environ.get("MUJOCO_GL", "")
    requested = os.environ.get("MUJOCO_GL", "").strip()
    if requested:
        _state["requested"] = requested
        if requested.lower() not in _MUJOCO_ACCEPTS and "mujoco" not in sys.modules:
            os.environ["MUJOCO_GL"] = "disable"  # physics still imports; check_rendering says why
    else:
        platform = os.environ.get("PYOPENGL_PLATFORM", "").strip().lower()
        chosen = platform if platform in BACKENDS else "egl"  # PyOpenGL's choice binds it
        if not platform and not _library_present("EGL") and _library_present("OSMesa"):
            chosen = "osmesa"
        os.environ["MUJOCO_GL"] = chosen
    _state["chosen"] = os.environ["MUJOCO_GL"]
    return _state["chosen"]


def requested_gl() -> str:
    """The MUJOCO_GL the user gave (or the one configure_gl chose when none was given)."""
    configure_gl()
    return _state["requested"] or _state["chosen"] or ""


def check_rendering(width: int = 16, height: int = 16) -> str:
    """Make a tiny `mujoco.Renderer` and render once; returns the backend that works.

    Raises RenderUnavailable naming what was tried: the backend in use (in this process) and,
    for the message, the other of EGL / OSMesa (in a subprocess). A success is cached.
    """
    if _state["checked"] is not None:
        return _state["checked"]
    value = requested_gl()
    key = value.lower()
    reasons: dict[str, str] = {}
    if key not in _MUJOCO_ACCEPTS:
        reasons["MUJOCO_GL"] = (f"value {value!r} is not a backend MuJoCo knows "
                                "(use egl or osmesa, or unset it)")
    elif key in _DISABLED:
        reasons["MUJOCO_GL"] = f"{value!r} disables rendering (use egl or osmesa, or unset it)"
    else:
        backend = key if key in _LABEL else "glfw"
        error = _missing_library(backend) or _try_in_process(width, height)
        if error is None:
            _state["checked"] = backend
            return backend
        reasons[_LABEL[backend]] = f"failed: {error}"
    for backend in BACKENDS:
        if _LABEL[backend] in reasons:
            continue
        error = _missing_library(backend) or _probe_subprocess(backend)
        reasons[_LABEL[backend]] = (f"failed: {error}" if error else
                                    f"works in a fresh process (set MUJOCO_GL={backend})")
    raise RenderUnavailable(value, reasons)


def configure_ffmpeg() -> str:
    """Point mediapy at imageio-ffmpeg's bundled ffmpeg binary; returns its path.

    ffmpeg 9 (imageio-ffmpeg 0.8) removed `-vsync`, which mediapy 1.2.7 still passes when it
    reads a video (google/mediapy PR #88, open); writing is unaffected. For such an ffmpeg,
    mediapy's ffmpeg calls get `-fps_mode` instead (its replacement since ffmpeg 5.1).
    """
    import imageio_ffmpeg
    import mediapy

    exe = imageio_ffmpeg.get_ffmpeg_exe()
    mediapy.set_ffmpeg(exe)
    if _ffmpeg_major(imageio_ffmpeg.get_ffmpeg_version()) >= 9:
        _patch_mediapy_vsync(mediapy)
    return exe


# ---------------------------------------------------------------------------------------------
# Private helpers


def _ffmpeg_major(version: str) -> int:
    digits = version.lstrip("nN").split(".")[0]
    return int(digits) if digits.isdigit() else 0


_VSYNC_TO_FPS_MODE = {"0": "passthrough", "1": "cfr", "2": "vfr"}


def _patch_mediapy_vsync(mediapy: object) -> None:
    run = getattr(mediapy, "_run_ffmpeg", None)
    if run is None or getattr(run, "_lbcs_fps_mode", False):
        return

    def run_ffmpeg(ffmpeg_args, *args, **kwargs):  # same signature as mediapy._run_ffmpeg
        argv = list(ffmpeg_args)
        for i, arg in enumerate(argv[:-1]):
            if arg == "-vsync":
                argv[i] = "-fps_mode"
                argv[i + 1] = _VSYNC_TO_FPS_MODE.get(argv[i + 1], argv[i + 1])
        return run(argv, *args, **kwargs)

    run_ffmpeg._lbcs_fps_mode = True  # type: ignore[attr-defined]
    mediapy._run_ffmpeg = run_ffmpeg  # type: ignore[attr-defined]


def _library_present(name: str) -> bool:
    if ctypes.util.find_library(name):
        return True
    for candidate in (f"lib{name}.so.1", f"lib{name}.so.8", f"lib{name}.so"):
        try:
            ctypes.CDLL(candidate)
        except OSError:
            continue
        return True
    return False


def _missing_library(backend: str) -> str | None:
    library = _LIBRARY.get(backend)
    if library is None or _library_present(library):
        return None
    return f"lib{library} not found"


def _try_in_process(width: int, height: int) -> str | None:
    """None if a Renderer renders here, else a one-line reason (C-level stderr noise muted)."""
    with _quiet_stderr(), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            import mujoco

            model = mujoco.MjModel.from_xml_string(
                '<mujoco><worldbody><geom size="1"/></worldbody></mujoco>')
            model.vis.global_.offwidth = max(width, 16)
            model.vis.global_.offheight = max(height, 16)
            with mujoco.Renderer(model, max(height, 16), max(width, 16)) as renderer:
                renderer.update_scene(mujoco.MjData(model))
                renderer.render()
        except Exception as err:
            return _one_line(f"{type(err).__name__}: {err}")
    return None


def _probe_subprocess(backend: str) -> str | None:
    env = {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"}
    env["MUJOCO_GL"] = backend
    try:
        done = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True,
                              text=True, timeout=_PROBE_TIMEOUT_S)
    except (OSError, subprocess.TimeoutExpired) as err:
        return _one_line(f"{type(err).__name__}: {err}")
    if done.returncode == 0:
        return None
    lines = [line for line in done.stdout.splitlines() if line.strip()]
    return _one_line(lines[-1] if lines else f"probe exited {done.returncode}")


@contextlib.contextmanager
def _quiet_stderr() -> Iterator[None]:
    """Mute file descriptor 2 (Mesa, GLFW and EGL print there from C)."""
    try:
        saved = os.dup(2)
    except OSError:
        yield
        return
    with tempfile.TemporaryFile() as sink:
        try:
            sys.stderr.flush()
            os.dup2(sink.fileno(), 2)
            yield
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)


def _one_line(text: str, limit: int = 240) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."
