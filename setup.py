"""Build of the optional compiled steering loop; everything else is in pyproject.toml.

``cbf_ompl/_first_order.c`` is a plain C library (no Python API) that
``cbf_ompl/compiled_step.py`` loads with ctypes. It must give the same bits
as the Python loop, hence: no floating-point contraction into FMAs, and no
sin/cos/pow builtins (GCC would fuse sin and cos into sincos and rewrite
pow(x, 2) as x * x; CPython calls the C library's sin, cos and pow). The
extension is optional: if it does not build, the package installs and runs
the Python loop.
"""

import sys

from setuptools import Extension, setup

if sys.platform == "win32":
    args: list[str] = ["/O2", "/fp:precise"]
    libs: list[str] = []
else:
    args = ["-O2", "-std=c99", "-ffp-contract=off", "-fno-builtin-sin", "-fno-builtin-cos", "-fno-builtin-pow"]
    libs = ["m"]

setup(
    ext_modules=[
        Extension(
            "cbf_ompl._first_order",
            sources=["cbf_ompl/_first_order.c"],
            extra_compile_args=args,
            libraries=libs,
            optional=True,
        )
    ]
)
