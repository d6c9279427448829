"""The compiled part of cellseq: robots/native/statecheck.cpp, linked against coal.

Headers and the library come from wheels named in pyproject's [build-system] requires
(libcoal, the very version the runtime dependencies pin, with cmeel-boost; cmeel-eigen;
pybind11), found through their distribution metadata: that works in pip's isolated build
environment, where those wheels sit in a temporary prefix, and outside it. Nothing is
taken from the system but a C++17 compiler. At run time robots.statecheck imports coal
first, which loads the same libcoal.so from the installed wheel.
"""

from importlib.metadata import distribution

from pybind11.setup_helpers import Pybind11Extension
from setuptools import setup


def _cmeel(dist: str, sub: str) -> str:
    return str(distribution(dist).locate_file(f"cmeel.prefix/{sub}"))


setup(
    ext_modules=[
        Pybind11Extension(
            "robots._statecheck",
            ["robots/native/statecheck.cpp"],
            include_dirs=[_cmeel("cmeel-eigen", "include/eigen3"), _cmeel("libcoal", "include")],
            library_dirs=[_cmeel("libcoal", "lib")],
            libraries=["coal"],
            cxx_std=17,
            extra_compile_args=["-O2"],
        )
    ]
)
