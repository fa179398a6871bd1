"""Installs sb3_slil_zoo.pth at the root of site-packages (setup.cfg holds everything else).

The .pth file is what makes ``--algo slil`` appear in RL-Zoo right after ``pip install`` (see
sb3_slil_zoo_hook.py).  setuptools has no declarative way to put a file there, so the regular build copies it
next to the packages and the editable (PEP 660) build appends it to the editable wheel.
"""

from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py
from setuptools.command.editable_wheel import editable_wheel

PTH = "sb3_slil_zoo.pth"


class build_py_with_pth(build_py):
    def run(self):
        super().run()
        if not self.editable_mode:
            self.copy_file(PTH, str(Path(self.build_lib) / PTH))


class editable_wheel_with_pth(editable_wheel):
    def _create_wheel_file(self, bdist_wheel):
        from wheel.wheelfile import WheelFile

        wheel_path = super()._create_wheel_file(bdist_wheel)
        with WheelFile(wheel_path, "a") as wheel:
            wheel.write(PTH, PTH)
        return wheel_path


setup(cmdclass={"build_py": build_py_with_pth, "editable_wheel": editable_wheel_with_pth})
