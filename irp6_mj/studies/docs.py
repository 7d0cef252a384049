"""Generated sections of README.md and of the pages in docs/: every number there comes from
this module's functions.

Sections are delimited by ``<!-- BEGIN name -->`` and ``<!-- END name -->``; each lives in
one document (:data:`DOCUMENTS`), and ``python scripts/regenerate.py`` rewrites them (and
REPRODUCTION.md). Links a section writes relative to the repository root (``videos/...``)
are rebased for a page in docs/.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import numpy as np

from irp6_mj.model.equilibria import zero_torque_equilibria
from irp6_mj.model.mjcf import load_model
from irp6_mj.model.params import MOTOR_CURRENT_MAX, PAPER, TORQUE_CONSTANT

ROOT = Path(__file__).resolve().parents[2]


def _v(x: np.ndarray | float, digits: int = 4) -> str:
    arr = np.atleast_1d(np.asarray(x, dtype=float))
    return ", ".join(f"{v + 0.0:.{digits}g}" for v in arr)


def parameter_table() -> str:
    """Markdown table: paper value / model value (read from the compiled MJCF) / why."""
    m = load_model()
    links = [m.body(f"link{i}").id for i in range(1, 7)]
    rows: list[tuple[str, str, str, str]] = []
    for i in range(6):
        j = i + 1
        b = links[i]
        paper = f"a = {PAPER.a[i]:g} m, alpha = {PAPER.alpha[i] / np.pi:+g}π, d = {PAPER.d[i]:g} m"
        rows.append((f"joint {j}: a_{i}, alpha_{i}, d_{j} (Table 1)", paper,
                     f"body pos ({_v(m.body_pos[b])}), quat ({_v(m.body_quat[b])}), hinge about z",
                     "modified DH placed as Reading 1"))  # fmt: skip
    paper_mass = ["0", "8", "29.78", "1", "3", "1"]
    paper_inertia = ["1.57, 1.57, 1.57", "0.79, 0.79, 0", "1.86, 7.43, 7.43", "160e-6 x3", "160e-6 x3", "4.096, 0, 0"]
    why_inertia = [
        "as tabulated",
        "Izz = 0 -> 1e-6: MuJoCo needs positive moments (a rod along z2, Reading 4)",
        "as tabulated",
        "as tabulated",
        "as tabulated",
        "violates Iyy + Izz >= Ixx; nearest valid tensor keeping the tabulated Izz "
        "(the joint-6 axis): Ixx = Iyy = 4.096/2 (Reading 4)",
    ]
    for i in range(6):
        b = links[i]
        rows.append((f"link {i + 1} mass [kg] (Table 2)", paper_mass[i], _v(m.body_mass[b]),
                     "MuJoCo refuses a moving body of mass 0; the mass sits on joint 1's axis, so it "
                     "changes nothing (Reading 3)" if i == 0 else "as tabulated"))  # fmt: skip
        rows.append((f"link {i + 1} inertia Ixx, Iyy, Izz [kg m^2]", paper_inertia[i], _v(m.body_inertia[b]),
                     why_inertia[i]))  # fmt: skip
        rows.append(
            (
                f"link {i + 1} mass centre [m]",
                "not given",
                _v(m.body_ipos[b]),
                "r = 0, the link frame origin: the neutral reading and the toolbox default (Reading 2)",
            )
        )
    rows.append(("products of inertia", "0", "0 (diagonal inertia)", "as tabulated"))
    rows.append(("reflected rotor inertia Jm eta^2 [kg m^2]",
                 f"Jm = {_v(PAPER.motor_inertia)} kg m^2, eta = {_v(PAPER.gear_ratio)} (Table 2)", _v(m.dof_armature),
                 "joint armature (Reading 5)"))  # fmt: skip
    rows.append(("viscous friction B eta^2 [N m s/rad]", "not given", _v(m.dof_damping),
                 "joint damping; B = motor-side values of the toolbox's PUMA 560 template the robot "
                 "object was built from (Reading 6)"))  # fmt: skip
    rows.append(("Coulomb friction [N m]", "not given", _v(m.dof_frictionloss),
                 "zero: MuJoCo's frictionloss is a constraint force, not in qfrc_passive, and the "
                 "paper's controllers evaluate F at qd0 = 0 (Reading 6)"))  # fmt: skip
    derived = TORQUE_CONSTANT * MOTOR_CURRENT_MAX * PAPER.gear_ratio
    rows.append(("torque limits [N m] (eq. 4-5)", "450, 250, 250, 67, 67, 67", _v(m.actuator_ctrlrange[:, 1]),
                 f"eq. 4 gives {_v(derived)}; the paper rounds to eq. 5, which is used (Reading 7)"))  # fmt: skip
    rows.append(("joint ranges [deg] (Table 1)", "±170, [-150, 50], [-25, 40], ±90, ±180, ±180",
                 "; ".join(f"[{np.rad2deg(lo):.4g}, {np.rad2deg(hi):.4g}]" for lo, hi in m.jnt_range),
                 f"controller constraints, limited = {bool(np.any(m.jnt_limited))}: q_int(4) and q_g(3) "
                 "lie outside (Reading 8); hard stops via load_model(hard_stops=True)"))  # fmt: skip
    rows.append(("gravity [m/s^2]", "not given (toolbox: 9.81)", _v(-m.opt.gravity[2]), "along -z of the base"))
    rows.append(("physics step / integrator", "modified Euler, Tp = 0.01 s", f"{m.opt.timestep:g} s max, RK4",
                 "MuJoCo steps the plant, chosen by the convergence test (Reading 13)"))  # fmt: skip
    out = ["| parameter | paper | model | why |", "|---|---|---|---|"]
    out += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows]
    return "\n".join(out)


def equilibria_table() -> str:
    """Markdown table of the model's zero-torque equilibria beside the paper's list."""
    eqs = zero_torque_equilibria()
    out = ["| q1 | q2 | q3 | q4 | q5 | q6 | stability |", "|---|---|---|---|---|---|---|"]
    free = eqs[0].free if eqs else ()
    for e in eqs:
        cells = ["any" if j in free else f"{e.q[j] / np.pi:+.3g}π" for j in range(6)]
        out.append("| " + " | ".join(cells) + f" | {'stable' if e.stable else 'unstable'} |")
    out.append("")
    out.append(
        f"{len(eqs)} equilibrium families; joints {', '.join(str(j + 1) for j in free)} are free (gravity does not "
        "depend on them). The paper lists q1 arbitrary, q2 = -π(m+1)/2, q3 = 0, q4 = -mπ, "
        "q5 = q6 = -π(m+1)/2 (m = 0, 1, 2)."
    )
    return "\n".join(out)


SECTIONS: dict[str, Callable[[], str]] = {"params": parameter_table, "equilibria": equilibria_table}


def replace_section(text: str, name: str, body: str) -> str:
    """Replace the body between the BEGIN/END markers of section ``name``."""
    pattern = re.compile(rf"(<!-- BEGIN {re.escape(name)} -->\n).*?(<!-- END {re.escape(name)} -->)", re.S)
    if not pattern.search(text):
        raise KeyError(f"README has no section markers for {name!r}")
    return pattern.sub(lambda mt: mt.group(1) + body.rstrip("\n") + "\n" + mt.group(2), text)


DOCUMENTS: dict[str, tuple[str, ...]] = {
    "README.md": ("media", "results", "numbers"),
    "docs/model.md": ("params", "equilibria"),
    "docs/robustness.md": ("robustness", "leaderboard"),
    "docs/performance.md": ("performance",),
}
"""Which generated sections each document holds (path relative to the repository root)."""


def _rebased(body: str, document: str) -> str:
    """``body``'s repository-relative links (``](videos/...)``, ``](docs/...)``) as seen from ``document``."""
    depth = document.count("/")
    if not depth:
        return body
    up = "../" * depth
    return re.sub(r"\]\((?!https?:|#|/|\.\./)([^)]+)\)", lambda mt: f"]({up}{mt.group(1)})", body)


def update_docs(root: Path = ROOT, sections: dict[str, Callable[[], str]] | None = None) -> list[Path]:
    """Regenerate ``sections`` (default: every one of :data:`SECTIONS`) in the documents of
    :data:`DOCUMENTS` under ``root``, each file atomically; the files written.

    Raises:
        KeyError: a section no document holds, or a document without a section's markers.
    """
    from irp6_mj.io import write_text

    wanted = dict(SECTIONS if sections is None else sections)
    homeless = [n for n in wanted if not any(n in names for names in DOCUMENTS.values())]
    if homeless:
        raise KeyError(f"no document holds the sections {homeless}")
    written = []
    for document, names in DOCUMENTS.items():
        todo = [n for n in names if n in wanted]
        if not todo:
            continue
        path = root / document
        text = path.read_text()
        for name in todo:
            text = replace_section(text, name, _rebased(wanted[name](), document))
        write_text(path, text)
        written.append(path)
    return written


def update_readme(path: Path = ROOT / "README.md", sections: dict[str, Callable[[], str]] | None = None) -> None:
    """Regenerate the generated sections (:func:`update_docs`; ``path``: the README of the
    repository whose documents are rewritten)."""
    update_docs(Path(path).parent, sections)


def _load_compare(path: Path) -> dict[str, dict]:
    import json

    rows = json.loads(path.read_text())
    return {m["controller"]: m for m in rows}


def results_section(runs: Path = ROOT / "runs" / "report") -> str:
    """The README's one results table: the ``paper`` scenario with both parameter sets, RMS
    tracking error of the arm (j1-3) and the wrist (j4-6), from ``irp6 report``'s record
    (``reproduction.json``); a run that moves under round-off prints as its ensemble's
    median and range (:mod:`irp6_mj.studies.ensemble`). REPRODUCTION.md has the rest."""
    import json

    from irp6_mj.studies.ensemble import merge_texts
    from irp6_mj.studies.reproduction import ensemble_samples
    from irp6_mj.studies.tables import md_rows, rms_over

    def one(data: dict) -> str:
        sets = {params: data["results"][f"paper-{params}"] for params in ("paper", "tuned")}
        rows = []
        for controller in sets["paper"]:
            cells = [controller]
            for params in ("paper", "tuned"):
                m = sets[params].get(controller)
                cells += (
                    ["-", "-"]
                    if m is None
                    else [f"{rms_over(m['rms_error_rad'], j):.3g}" for j in (range(3), range(3, 6))]
                )
            rows.append(tuple(cells))
        header = (
            "controller",
            "`paper` set: RMS j1-3 [rad]",
            "j4-6 [rad]",
            "`tuned` set: RMS j1-3 [rad]",
            "j4-6 [rad]",
        )
        return md_rows(rows, header)

    data = json.loads((Path(runs) / "reproduction.json").read_text())
    return merge_texts([one(d) for d in ensemble_samples(data)])


def numbers_section(runs: Path = ROOT / "runs" / "report") -> str:
    """The README's "which numbers hold on your machine" (:func:`irp6_mj.studies.numbers.readme_numbers`)."""
    from irp6_mj.studies.numbers import readme_numbers

    return readme_numbers(Path(runs))


def performance_section(path: Path = ROOT / "docs" / "bench_reference.json") -> str:
    """The Performance section from the committed benchmark reference run."""
    import json

    return performance_body(json.loads(path.read_text()))


def performance_body(bench: dict) -> str:
    """The body of the generated performance section for the bench JSON object ``bench``
    (``irp6 bench``'s): its markdown without the top heading, the sub-headings one level
    down (the section sits under the document's own heading)."""
    from irp6_mj.studies.bench import performance_markdown

    text = performance_markdown(bench)
    return text.replace("## Performance\n\n", "", 1).rstrip("\n").replace("\n### ", "\n#### ")


def robustness_section(runs: Path = ROOT / "runs") -> str:
    """What each controller tolerates and the fault runs, from the ``robustness.json`` of
    ``irp6 robustness`` with both parameter sets (the per-level tables stay in
    ``runs/robustness*/robustness.md``)."""
    import json

    from irp6_mj.studies.robustness import faults_table, tolerance_table

    out = []
    for params, folder in (("paper", "robustness"), ("tuned", "robustness-tuned")):
        data = json.loads((runs / folder / "robustness.json").read_text())
        out += [f"**Parameter set `{params}`** (`irp6 robustness --scenario paper --params {params}`)", ""]
        faults = faults_table(data)
        if faults:
            out += [f"#### Faults (nominal plant) (`{params}`)", "", *faults, ""]
        out += [f"#### Tolerated mismatch (`{params}`)", "", *tolerance_table(data), ""]
    return "\n".join(out).rstrip("\n")


def leaderboard_section(runs: Path = ROOT / "runs") -> str:
    """The robustness leaderboard from ``irp6 leaderboard``'s JSON (``runs/leaderboard/leaderboard.json``),
    rendered by :func:`irp6_mj.studies.leaderboard.output.readme_section` (the figure copied to
    ``videos/figures/leaderboard.png``)."""
    import json

    from irp6_mj.studies.leaderboard.output import readme_section

    doc = json.loads((runs / "leaderboard" / "leaderboard.json").read_text())
    return readme_section(doc, "videos/figures/leaderboard.png", heading="####")


def media_section(videos: Path = ROOT / "videos") -> str:
    """The README's first picture: the side-by-side GIF, links to the mp4s and the figures."""
    names = {"ctc-pd": "CTC-PD", "mpc": "MPC", "hybrid": "hybrid", "computed-torque": "computed torque"}
    out = ["![CTC-PD, MPC and the hybrid on the paper scenario](videos/compare.gif)", "",
           "*`paper` scenario, left to right: CTC-PD, MPC, hybrid. The translucent arm is the desired pose "
           "q_d; links of a joint outside its Table 1 limit turn red.*", ""]  # fmt: skip
    links = [f"[{names[n]}](videos/{n}.mp4)" for n in ("ctc-pd", "mpc", "hybrid") if (videos / f"{n}.mp4").exists()]
    if (videos / "compare.mp4").exists():
        links.append("[side by side](videos/compare.mp4)")
    out.append("Videos (H.264): " + " · ".join(links) + ".")
    figs = sorted((videos / "figures").glob("*.png"))
    if figs:
        out += ["", "Figures (positions against desired, torques against eq. 5, position errors; regenerated by "
                "`python scripts/regenerate.py`): " + " · ".join(f"[{f.stem}](videos/figures/{f.name})" for f in figs)
                + ".", "", "![the paper's three panels for each controller, compared](videos/figures/compare.png)"]  # fmt: skip
    return "\n".join(out)


SECTIONS.update(
    {
        "media": media_section,
        "results": results_section,
        "numbers": numbers_section,
        "performance": performance_section,
        "robustness": robustness_section,
        "leaderboard": leaderboard_section,
    }
)
