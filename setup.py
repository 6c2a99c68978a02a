"""ament_python package definition of amscr_ros (also installs as a plain pip package)."""

from __future__ import annotations

from glob import glob
from pathlib import Path

from setuptools import Extension, find_packages, setup
from setuptools.command.build_ext import build_ext

PACKAGE = "amscr_ros"
NODES = ("coil_driver", "rig_sim", "camera", "tracker", "predictor", "recorder", "sweep")


KERNELS = Extension(
    f"{PACKAGE}.model._ckernels",
    sources=[f"{PACKAGE}/model/_kernels.c"],
    extra_compile_args=["-O3", "-std=c11", "-fno-math-errno"],
    optional=True,  # without a compiler the package runs on its numpy path
)
"""The physics core's compiled kernels (amscr_ros/model/accel.py says how they are used)."""


class BuildKernels(build_ext):
    """build_ext that adds OpenMP when the compiler has it (else one thread, with a note)."""

    def build_extensions(self) -> None:
        import os

        # AMSCR_NO_OPENMP=1 builds the one-thread kernels on purpose (to test that path)
        omp = not os.environ.get("AMSCR_NO_OPENMP") and self._compiles_with(
            ["-fopenmp"], "#include <omp.h>\nint main(void) { return omp_get_num_procs() < 1; }\n"
        )
        # without the runtime, the SIMD pragmas alone where the compiler has them
        simd = not omp and self._compiles_with(["-fopenmp-simd"], "int main(void) { return 0; }\n")
        for ext in self.extensions:
            if omp:
                ext.extra_compile_args = [*ext.extra_compile_args, "-fopenmp"]
                ext.extra_link_args = [*ext.extra_link_args, "-fopenmp"]
            else:
                ext.define_macros = [*ext.define_macros, ("AMSCR_NO_OPENMP", "1")]
                if simd:
                    ext.extra_compile_args = [*ext.extra_compile_args, "-fopenmp-simd"]
        if not omp:
            print(
                "note: the compiler has no OpenMP (-fopenmp); the compiled kernels of "
                f"{PACKAGE}.model run on one thread"
            )
        super().build_extensions()

    def _compiles_with(self, flags: list[str], source: str) -> bool:
        """Whether ``source`` (a C program) compiles and links with ``flags``."""
        import os
        import tempfile

        from setuptools.errors import CompileError, LinkError

        with tempfile.TemporaryDirectory() as tmp:
            src = os.path.join(tmp, "probe.c")
            with open(src, "w") as f:
                f.write(source)
            try:
                objs = self.compiler.compile([src], output_dir=tmp, extra_postargs=flags)
                self.compiler.link_executable(objs, "probe", output_dir=tmp, extra_postargs=flags)
            except (CompileError, LinkError):
                return False
        return True


def _data_files() -> list[tuple[str, list[str]]]:
    """Files a ROS install needs under share/amscr_ros (configs, launch, msg defs)."""
    files = [
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", sorted(glob("launch/*.py"))),
    ]
    for folder in sorted({p.parent for p in Path("config").rglob("*.yaml")}):
        files.append((f"share/{PACKAGE}/{folder}", sorted(str(p) for p in folder.glob("*.yaml"))))
    return files


setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    package_data={PACKAGE: ["py.typed"]},
    data_files=_data_files(),
    ext_modules=[KERNELS],
    cmdclass={"build_ext": BuildKernels},
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="amscr_ros maintainers",
    maintainer_email="maintainers@amscr-ros.org",
    description="Energy-model engine and ROS 2 nodes for magnetic soft continuum robots",
    license="Apache-2.0",
    python_requires=">=3.10",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [f"amscr = {PACKAGE}.cli:main"]
        # the nodes start in nodes/entry.py: signals handled before rclpy is imported
        + [f"{node} = {PACKAGE}.nodes.entry:{node}" for node in NODES],
    },
)
