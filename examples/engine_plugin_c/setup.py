"""The compiled part: setuptools builds ``_csweep`` from C with the machine's compiler."""

from setuptools import Extension, setup

setup(ext_modules=[Extension("shearzone_example_c_engine._csweep",
                             sources=["src/shearzone_example_c_engine/_csweep.c"],
                             extra_compile_args=["-O2"])])
