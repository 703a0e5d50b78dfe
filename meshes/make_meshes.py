"""Regenerate the meshes graspkit ships: `python meshes/make_meshes.py`.

The bean is package data: ``graspkit/data/bean.off`` is the file the installed package reads
(`graspkit.api.default_mesh`) and ``meshes/bean.off`` is a byte-identical copy written here for
the clone's examples (tests/test_package.py checks they match). The other meshes are test and
example meshes only and are not packaged.
"""

from __future__ import annotations

import os
import shutil

from graspkit.shapes import bean, box, icosphere, write_off

HERE = os.path.dirname(os.path.abspath(__file__))
PACKAGE_DATA = os.path.join(os.path.dirname(HERE), "graspkit", "data")

if __name__ == "__main__":
    packaged = os.path.join(PACKAGE_DATA, "bean.off")
    write_off(packaged, *bean(4))
    shutil.copyfile(packaged, os.path.join(HERE, "bean.off"))
    write_off(os.path.join(HERE, "icosphere3.off"), *icosphere(3))
    write_off(os.path.join(HERE, "box.off"), *box((1.0, 0.6, 0.4), 6))
    print("wrote graspkit/data/bean.off (copied to meshes/bean.off), icosphere3.off, box.off")
