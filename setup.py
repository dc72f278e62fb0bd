"""The package's one compiled part: learner.kernel=fused's C passes (learners/_rbf_fused.c).

Everything else is in pyproject.toml. The extension is optional: without a C compiler the
install still succeeds, and kernel=fused is refused in one line.
"""

from setuptools import Extension, setup

FLAGS = [
    "-O3",
    # sums may be reordered (vectorised), as the kernel's docs say; NaN and inf keep their
    # meaning (no -ffinite-math-only): a diverged row is detected by isfinite
    "-fno-math-errno", "-fno-trapping-math", "-fno-signed-zeros", "-fassociative-math",
]  # fmt: skip

setup(
    ext_modules=[
        Extension("learners._rbf_fused", ["learners/_rbf_fused.c"], extra_compile_args=FLAGS,
                  optional=True)
    ]
)  # fmt: skip
