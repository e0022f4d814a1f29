"""Run a LeRobot CLI with a virtual SDL game controller whose sticks follow a script (no hardware).

    python tests/virtual_gamepad.py SCRIPT_JSON lerobot-record --teleop.type=grasp_gamepad ...

SDL (the library pygame and LeRobot's gamepad reader use) can attach a *virtual* game controller
(``SDL_JoystickAttachVirtual``); it is then the first SDL-mapped controller, so LeRobot's own
``GamepadController`` opens and reads it like a real pad. The script is a list of
``[seconds, {axis: value}]``, played once the recorder announces its first episode; axes are SDL game-controller axes: leftx lefty rightx righty triggerleft
triggerright, in [-1, 1] (sticks: up is -1, as on a real pad).
"""

import ctypes
import glob
import json
import os
import sys
import threading
import time
from importlib.metadata import entry_points

AXES = {"leftx": 0, "lefty": 1, "rightx": 2, "righty": 3, "triggerleft": 4, "triggerright": 5}
SDL_JOYSTICK_TYPE_GAMECONTROLLER = 1


def attach_virtual_pad():
    import pygame

    pygame.init()
    libs = os.path.join(os.path.dirname(pygame.__file__), os.pardir, "pygame_ce.libs")
    found = glob.glob(os.path.join(libs, "libSDL2-2*.so*"))
    sdl = ctypes.CDLL(found[0]) if found else ctypes.CDLL("libSDL2-2.0.so.0")
    sdl.SDL_JoystickAttachVirtual.restype = ctypes.c_int
    sdl.SDL_JoystickOpen.restype = ctypes.c_void_p
    sdl.SDL_JoystickSetVirtualAxis.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int16]
    index = sdl.SDL_JoystickAttachVirtual(SDL_JOYSTICK_TYPE_GAMECONTROLLER, len(AXES), 15, 0)
    if index < 0:
        raise RuntimeError("SDL could not attach a virtual game controller")
    handle = sdl.SDL_JoystickOpen(index)

    def set_axis(name: str, value: float) -> None:
        raw = int(max(-1.0, min(1.0, value)) * (32768 if value < 0 else 32767))
        sdl.SDL_JoystickSetVirtualAxis(handle, AXES[name], max(-32768, min(32767, raw)))

    return set_axis


def _signal_on_recording(event: threading.Event) -> None:
    """Set ``event`` when the recorder announces its first episode (its ``log_say``, patched before import)."""
    import lerobot.utils.utils as utils

    say = utils.log_say

    def log_say(text, *args, **kwargs):
        if str(text).startswith("Recording episode"):
            event.set()
        return say(text, *args, **kwargs)

    utils.log_say = log_say


def main() -> None:
    script = json.loads(sys.argv[1])
    cli = sys.argv[2]
    sys.argv = [cli, *sys.argv[3:]]
    set_axis = attach_virtual_pad()
    started = threading.Event()
    _signal_on_recording(started)

    def play():
        started.wait(timeout=120)
        for seconds, axes in script:
            for name, value in axes.items():
                set_axis(name, value)
            time.sleep(seconds)
        for name in AXES:
            set_axis(name, -1.0 if name.startswith("trigger") else 0.0)

    threading.Thread(target=play, daemon=True).start()
    (entry,) = [e for e in entry_points(group="console_scripts") if e.name == cli]
    entry.load()()


if __name__ == "__main__":
    main()
