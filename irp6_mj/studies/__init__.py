"""Studies built on runs: benchmarks (:mod:`~irp6_mj.studies.bench`), robustness
(:mod:`~irp6_mj.studies.robustness`), the PD gain search (:mod:`~irp6_mj.studies.tuning`),
the MPC beyond the paper (:mod:`~irp6_mj.studies.beyond`, its outputs :mod:`~irp6_mj.studies.beyond_output`), and the generated documents:
REPRODUCTION.md (:mod:`~irp6_mj.studies.report` runs it, :mod:`~irp6_mj.studies.reproduction` renders it; its ensembles of runs that move under round-off: :mod:`~irp6_mj.studies.ensemble`; what the README says of its numbers: :mod:`~irp6_mj.studies.numbers`) and the generated sections of README.md and docs/
(:mod:`~irp6_mj.studies.docs`).
"""
