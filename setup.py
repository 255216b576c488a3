"""The one compiled part: robotpolish._ctext, the text of programs and CSVs (optional: without a C
compiler the install goes on and robotpolish formats the same text with numpy)."""

from setuptools import Extension, setup

setup(ext_modules=[Extension("robotpolish._ctext", ["robotpolish/_ctext.c"], optional=True,
                             extra_compile_args=["-O2"])])
