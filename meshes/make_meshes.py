"""Regenerate the meshes graspkit ships: `python meshes/make_meshes.py`."""

from __future__ import annotations

import os

from graspkit.shapes import bean, box, icosphere, write_off

HERE = os.path.dirname(os.path.abspath(__file__))

if __name__ == "__main__":
    write_off(os.path.join(HERE, "bean.off"), *bean(4))
    write_off(os.path.join(HERE, "icosphere3.off"), *icosphere(3))
    write_off(os.path.join(HERE, "box.off"), *box((1.0, 0.6, 0.4), 6))
    print("wrote bean.off, icosphere3.off, box.off")
