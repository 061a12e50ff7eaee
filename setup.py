"""Build step of hdc-pin: the compiled rollout backend (hdc_pin/rollout/compiled_rk4.cpp).

Everything else is in pyproject.toml. The extension uses only Pinocchio's
header-only templates, from the ``libpinocchio`` and ``cmeel-eigen`` build
requirements (they install Pinocchio's, Boost's and Eigen's headers under
``site-packages/cmeel.prefix/include``). It needs a C++17 compiler. If it
cannot be built the package installs without it (a warning says why) and the
``rk4`` backend does the work; ``HDC_PIN_REQUIRE_EXTENSION=1`` makes a failed
build an error instead (the Makefile sets it).
"""

from __future__ import annotations

import os
import site
import sys
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

#: Pinocchio's own compile definitions (lib/cmake/pinocchio), needed for its joint variant.
DEFINES = [
    ("BOOST_MPL_LIMIT_LIST_SIZE", "30"),
    ("BOOST_MPL_LIMIT_VECTOR_SIZE", "30"),
    ("BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", None),
    ("BOOST_FUSION_INVOKE_MAX_ARITY", "12"),
]


def cmeel_include_dirs() -> list[str]:
    """The include folders of the Pinocchio, Boost and Eigen headers installed by cmeel packages."""
    bases = [*sys.path, *site.getsitepackages(), site.getusersitepackages()]
    for base in bases:
        include = Path(base) / "cmeel.prefix" / "include"
        if (include / "pinocchio" / "algorithm" / "centroidal.hpp").is_file():
            folders = [include, include / "eigen3"]
            missing = [f for f in folders if not f.is_dir()]
            if missing:
                raise RuntimeError(f"no Eigen headers under {include} (the cmeel-eigen build requirement)")
            return [str(f) for f in folders]
    raise RuntimeError("no Pinocchio headers found (the libpinocchio build requirement)")


class OptionalBuildExt(build_ext):
    """Builds the extension, or warns and goes on without it (unless HDC_PIN_REQUIRE_EXTENSION=1)."""

    def build_extension(self, ext: Extension) -> None:
        try:
            ext.include_dirs = [*cmeel_include_dirs(), *ext.include_dirs]
            super().build_extension(ext)
        except Exception as e:  # a missing compiler or headers: the package still works without it
            if os.environ.get("HDC_PIN_REQUIRE_EXTENSION", "") not in ("", "0"):
                raise
            print(f"warning: hdc-pin's compiled rollout backend was not built ({e}); the rk4 backend is used", file=sys.stderr)


setup(
    ext_modules=[
        Extension(
            "hdc_pin.rollout._compiled_rk4",
            sources=["hdc_pin/rollout/compiled_rk4.cpp"],
            define_macros=DEFINES,
            extra_compile_args=["-std=c++17", "-O2", "-fvisibility=hidden", "-Wno-deprecated-declarations"],
            language="c++",
        )
    ],
    cmdclass={"build_ext": OptionalBuildExt},
)
