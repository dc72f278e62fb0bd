"""The package's compiled parts, all optional (without a C compiler the install still
succeeds): learner.kernel=fused's C passes (learners/_rbf_fused.c), refused in one line
without them; RK4's stage arithmetic in one call, bit for bit numpy's (framework/_rk4.c), which the
dynamics use where it is built; the leg chain's CoM and top placement in one call
(robots/_leg_kinematics.c), which the leg robots use where it is built and proven bit for bit
the numpy lines'; the ground's wrench on the leg's foot (robots/_ground_wrench.c), which
leg_balance's sensors use where it is built, Pinocchio's RNEA otherwise (equal to rounding);
the batch's contact problems by ADMM in one call (framework/_contact_admm.c), which the
standing robots use where it is built, Pinocchio's solver robot by robot otherwise (equal to
the solvers' tolerance).

Everything else is in pyproject.toml.
"""

from setuptools import Extension, setup

FLAGS = [
    "-O3",
    # sums may be reordered (vectorised), as the kernel's docs say; NaN and inf keep their
    # meaning (no -ffinite-math-only): a diverged row is detected by isfinite
    "-fno-math-errno", "-fno-trapping-math", "-fno-signed-zeros", "-fassociative-math",
]  # fmt: skip

EXACT_FLAGS = [
    "-O3",  # vectorises the elementwise loops only: no sum is reordered without fast-math
    # torch's roundings, no others: no contraction into FMAs but the fma() calls it writes
    "-ffp-contract=off", "-fno-fast-math",
]  # fmt: skip

setup(
    ext_modules=[
        Extension("learners._rbf_fused", ["learners/_rbf_fused.c"], extra_compile_args=FLAGS,
                  optional=True),
        Extension("framework._rk4", ["framework/_rk4.c"], depends=["framework/_float64_buffer.h"],
                  extra_compile_args=EXACT_FLAGS, optional=True),
        Extension("robots._leg_kinematics", ["robots/_leg_kinematics.c"],
                  depends=["framework/_float64_buffer.h"], extra_compile_args=EXACT_FLAGS,
                  optional=True),
        Extension("robots._ground_wrench", ["robots/_ground_wrench.c"],
                  depends=["framework/_float64_buffer.h"], extra_compile_args=EXACT_FLAGS,
                  optional=True),
        Extension("framework._contact_admm", ["framework/_contact_admm.c"],
                  depends=["framework/_float64_buffer.h"], extra_compile_args=["-O3"],
                  optional=True),
    ]
)  # fmt: skip
