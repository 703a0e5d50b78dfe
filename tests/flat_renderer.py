"""A renderer for tests, importable by render's child processes (put on PYTHONPATH): it draws a
flat image whose grey level is the scene's geometry count, so the parent can tell the frames apart.

When FLAT_RENDER_LOG names a directory, each frame records there when it was drawn. When
FLAT_RENDER_MEET is also set to n, a frame is only drawn once n frames have started (it fails after
60 s otherwise): children that run one after another can never meet, children side by side do."""

import glob
import os
import time

import numpy as np


class Flat:
    name = "flat"
    frames_per_process = 1

    def render(self, scene, camera) -> np.ndarray:
        log = os.environ.get("FLAT_RENDER_LOG")
        start = time.time()
        if log:
            open(os.path.join(log, f"{os.getpid()}.start"), "w").close()
            meet = int(os.environ.get("FLAT_RENDER_MEET", "0"))
            while len(glob.glob(os.path.join(log, "*.start"))) < meet:
                if time.time() - start > 60:
                    raise RuntimeError(f"no {meet} frames drawn at the same time")
                time.sleep(0.02)
        time.sleep(0.2)
        if log:
            with open(os.path.join(log, f"{os.getpid()}.txt"), "w") as fh:
                fh.write(f"{start} {time.time()}")
        return np.full((camera.height, camera.width, 3), len(scene.geometries), dtype=np.uint8)
