"""``make bench``: time the pipeline's steps and print one table (timing targets live here, never in tests).

FE rows use the foot-like reference mesh (the phantom filled by TetGen, bone tagged inside the phantom
bones) at the paper's size (~66k tets) and at about 10× that, each run in its own process so that its
peak memory is its own. The standing problem: top 3 mm of the leg fixed (CSM, ω = 1000 s⁻¹), nodes
within 3 mm of the sole as contact candidates (paper penalty, SI), ground pushed by 608 N.
"""

from __future__ import annotations

import json
import platform
import resource
import subprocess
import sys
import tempfile
import time
from datetime import datetime
from pathlib import Path

import numpy as np

from flatfoot import bench_articulated, bench_hyperelastic, bench_sweep, config, pipeline, reproducibility, standing
from flatfoot.fe import (
    assembly,
    constraints,
    contact,
    integrate,
    materials,
    solvers,
)
from flatfoot.fe.reference_meshes import foot_like_mesh
from flatfoot.fe.verification import skfem_stiffness
from flatfoot.io import paths
from flatfoot.patient import inventory, load_patient
from flatfoot.patient.phantom import write_phantom

#: (edge of the remeshed skin mm, TetGen max volume mm³) for the two FE benchmark sizes
SIZES = {"paper": (5.0, 35.0), "10x": (2.4, 3.3)}


def _peak_rss_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2


def fe_case(size: str, steps: int | None = None, skfem: bool = True) -> dict:
    """All FE timings for one mesh size; ``steps`` limits the time steps (extrapolated to 0.1 s)."""
    out: dict = {"size": size}
    t0 = time.perf_counter()
    mesh = foot_like_mesh(*SIZES[size])
    out.update(mesh_s=time.perf_counter() - t0, nodes=len(mesh.nodes), tets=len(mesh.tets))
    mats = materials.load_materials()
    t0 = time.perf_counter()
    P = assembly.assemble_partial(mesh.nodes, mesh.tets, mesh.material, mesh.names)
    K = P.K_ela(mats)
    out["assembly_first_s"] = time.perf_counter() - t0
    warm = []
    for _ in range(3):
        t0 = time.perf_counter()
        P = assembly.assemble_partial(mesh.nodes, mesh.tets, mesh.material, mesh.names)
        K = P.K_ela(mats)
        warm.append(time.perf_counter() - t0)
    out["assembly_s"] = min(warm)
    t0 = time.perf_counter()
    K, C, M = P.K_ela(mats), P.K_vis(mats), P.M(mats)
    out["reassembly_s"] = (time.perf_counter() - t0) / 3
    if skfem:
        t0 = time.perf_counter()
        K_ref = skfem_stiffness(mesh, mats)
        out["skfem_assembly_s"] = time.perf_counter() - t0
        out["K_vs_skfem_rel_diff"] = float(abs(K - K_ref).max() / abs(K_ref).max())
        del K_ref
    z = mesh.nodes[:, 2]
    top, cand = np.flatnonzero(z > z.max() - 0.003), np.flatnonzero(z < z.min() + 0.003)
    model = integrate.Model(mesh.nodes, K, C, M, constraints.fixed_nodes(top), None, contact.paper_penalty(cand),
                            contact.Ground(608.0, 1.0))
    out.update(free_dof=model.n_dof - 3 * len(top), candidates=len(cand))
    dt, t_end = 1e-4, 0.1
    stepper = integrate.make_stepper(model, dt)
    out.update(factorisation_s=stepper.setup_s["factorisation_s"], flexibility_s=stepper.setup_s["flexibility_s"])
    b = np.random.default_rng(0).normal(size=len(stepper.free))
    stepper.factor.solve(b)
    t0 = time.perf_counter()
    for _ in range(5):
        stepper.factor.solve(b)
    out["solve_step_s"] = (time.perf_counter() - t0) / 5
    n_full = int(round(t_end / dt))
    n_run = n_full if steps is None else min(steps, n_full)
    final, hist, timings = integrate.simulate(model, dt, n_run * dt, record_every=10, progress=False,
                                              stepper=stepper)
    out["steps_run"] = n_run
    out["steps_s"] = timings["steps_s"]
    scale = n_full / n_run
    out["total_0.1s_s"] = out["factorisation_s"] + out["flexibility_s"] + timings["steps_s"] * scale
    out["floor_0.1s_s"] = out["factorisation_s"] + timings["step_solves_s"] * scale
    out["ratio_to_floor"] = out["total_0.1s_s"] / out["floor_0.1s_s"]
    out["contact_force_N"] = float(final.contact_f.sum())
    out["solver"] = solvers.report(stepper.factor)
    out["peak_rss_GB"] = _peak_rss_gb()
    return out


def _fe_subprocess(size: str, steps: int | None, skfem: bool) -> dict:
    code = (f"import json, flatfoot.bench as b; print('@@' + json.dumps(b.fe_case({size!r}, {steps!r}, {skfem!r})))")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    for line in run.stdout.splitlines():
        if line.startswith("@@"):
            return json.loads(line[2:])
    raise RuntimeError(f"benchmark '{size}' failed:\n{run.stderr[-3000:]}")


def _timed(label: str, fn, rows: list, target: str = ""):
    t0 = time.perf_counter()
    out = fn()
    rows.append((label, f"{time.perf_counter() - t0:.3f}", target))
    return out


#: the standing run's time targets (s) on 2 cores: issue 7 for the paper profile, issue 32 for the converged one
STANDING_TARGETS = {"paper": "≤ 15", "converged": "≤ 60"}


def standing_rows(profile: str, patient_id: str = "bodyparts3d_right_foot",
                  chapters_from: str | None = None) -> list[tuple[str, str, str]]:
    """The balanced-standing run on the default foot's chapter-3 mesh at the profile's step (issue 7: ≤ 15 s on
    2 cores for the paper profile; issue 32: ≤ 60 s for the converged one), built and run in this process; needs
    the chapters run (``make book``). ``chapters_from``: the profile whose chapters 1–2 this one shares (the
    converged profile's mesh is built beside the paper book's, chapter 5)."""
    root = pipeline.build_root(profile)
    if not (root / "runs" / patient_id / pipeline.CHAPTERS["mesh"] / "volume_mesh.npz").is_file():
        return [(f"standing, {profile}, {patient_id}: not measured", "", "run `make book` first")]
    patient = load_patient(paths.DATA / "patients" / patient_id)
    shared = pipeline.build_root(chapters_from or profile)
    s, c = pipeline.load_stage(patient, "surfaces", shared), pipeline.load_stage(patient, "connective", shared)
    mesh = pipeline.load_stage(patient, "mesh", root)
    prof = config.load_profile(profile)
    tendons, axes = c.tendons, s.axes
    body_weight = patient.subject.body_weight_N
    p = prof.standing
    t0 = time.perf_counter()
    sm = standing.build(mesh, tendons, body_weight, axes.up, p)
    t_build = time.perf_counter() - t0
    _, _, tim = integrate.simulate(sm.model, p.dt_s, p.t_end_s, progress=False)
    t_run = time.perf_counter() - t0
    t0 = time.perf_counter()
    integrate.static_equilibrium(sm.model)
    t_static = time.perf_counter() - t0
    pre = f"standing, {profile}, {patient_id} ({len(mesh.nodes_mm):,} nodes)"
    return [(f"{pre}: model (assembly, materials, loads) (s)", f"{t_build:.2f}", ""),
            (f"{pre}: factorisation + contact flexibility (s)",
             f"{tim['factorisation_s'] + tim['flexibility_s']:.2f}", ""),
            (f"{pre}: {tim['n_steps']} steps of {p.dt_s * 1e3:g} ms (s)", f"{tim['steps_s']:.2f}", ""),
            (f"{pre}: whole 0.1 s run incl. model (s)", f"{t_run:.2f}", STANDING_TARGETS.get(profile, "")),
            (f"{pre}: static equilibrium (s)", f"{t_static:.2f}", "")]


def machine_rows() -> list[tuple[str, str, str]]:
    """What this machine is and how fast, so that book times from different machines can be compared: the CPU model,
    a pure-Python loop and a 2000³ matrix product (the FE floors of ``../shared/research/performance.md`` were measured
    on a Sapphire-Rapids Xeon reaching 123 GFLOP/s in numpy's dgemm on 2 threads, at 4000³)."""
    names = reproducibility.cpu_models()
    model = f"{names[0]} × {len(names)}" if names else (platform.processor() or "unknown")
    t0 = time.perf_counter()
    total = 0
    for i in range(2_000_000):
        total += i
    loop_s = time.perf_counter() - t0
    a = np.random.default_rng(0).random((2000, 2000))
    a @ a  # first touch
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        a @ a
        best = min(best, time.perf_counter() - t0)
    k = reproducibility.fingerprint()
    return [("machine: CPU", model, ""),
            ("machine: numerical kernels (NumPy / BLAS / MKL)", f"{k['numpy_dispatch']} / {k['blas_cores']} / "
             f"{k['mkl_cbwr']}", "pinned" if reproducibility.pinned(k) else "not pinned: figures may differ"),
            ("machine: pure-Python loop, 2·10⁶ additions (s)", f"{loop_s:.3f}", ""),
            ("machine: numpy dgemm 2000³ (GFLOP/s)", f"{2 * 2000 ** 3 / best / 1e9:.0f}", "")]


def busy_s(intervals: list[tuple[float, float]]) -> float:
    """Length of the union of the (start, end) intervals (s): the time during which at least one ran."""
    total, reach = 0.0, -np.inf
    for start, end in sorted(intervals):
        if end > reach:
            total += end - max(start, reach)
            reach = end
    return total


def book_rows(profile: str, patient: str = "bodyparts3d_right_foot") -> list[tuple[str, str, str]]:
    """Each chapter's execution time from papermill's record in the executed notebooks, their sum, and the wall time
    while any of them ran (chapters that do not depend on each other run side by side; issue 7: the paper-profile
    book ≤ 5 min; the ci profile of all notebooks ≤ 3 min)."""
    folder = paths.BUILD / "executed" / profile / patient
    books = sorted(folder.glob("[0-9][0-9]_*.ipynb"))
    if not books:
        return [(f"book, {profile}, {patient}: not measured", "", f"run `make book PROFILE={profile}` first")]
    rows, spans = [], {}
    for nb in books:
        pm = json.loads(nb.read_text())["metadata"].get("papermill", {})
        d = float(pm.get("duration") or 0.0)
        start = datetime.fromisoformat(pm["start_time"]).timestamp() if pm.get("start_time") else 0.0
        spans[nb.stem] = (start, start + d)
        rows.append((f"book, {profile}: {nb.stem} (s)", f"{d:.1f}", ""))
    target = "≤ 300" if profile == "paper" else "≤ 180"
    for what, names in (("chapters 00–06, the paper's sections", [n for n in spans if n < "07"]),
                        ("all chapters, with the surgical sweep", list(spans))):
        total = sum(spans[n][1] - spans[n][0] for n in names)
        rows.append((f"book, {profile}: {what}, sum of the chapters (s)", f"{total:.1f}", ""))
        rows.append((f"book, {profile}: {what}, wall time while any ran (s)",
                     f"{busy_s([spans[n] for n in names]):.1f}", target))
    return rows


def main(profile: str = "paper", sizes: tuple[str, ...] = ("paper", "10x")) -> int:
    rows: list[tuple[str, str, str]] = machine_rows()
    with tempfile.TemporaryDirectory() as tmp:
        folder = _timed("phantom: generate patient folder (s)", lambda: write_phantom(Path(tmp) / "phantom"), rows)
        ph = _timed("phantom: load + validate (s)", lambda: load_patient(folder), rows)
        _timed("phantom: surface table (s)", lambda: inventory.surface_table(ph), rows)
    foot = _timed("default foot: load + validate, 30 files (s)",
                  lambda: load_patient(paths.DATA / "patients" / "bodyparts3d_right_foot"), rows)
    _timed("default foot: surface table (s)", lambda: inventory.surface_table(foot), rows)
    for size in sizes:
        print(f"… FE benchmark, {size} mesh", file=sys.stderr, flush=True)
        r = _fe_subprocess(size, None if size == "paper" else 20, True)
        p = f"FE {size}"
        rows += [
            (f"{p}: mesh nodes / tets / free DOF / contact candidates",
             f"{r['nodes']} / {r['tets']} / {r['free_dof']} / {r['candidates']}", ""),
            (f"{p}: TetGen foot-like mesh (s)", f"{r['mesh_s']:.2f}", ""),
            (f"{p}: assembly from scratch, first call in process (s)", f"{r['assembly_first_s']:.3f}", ""),
            (f"{p}: assembly from scratch, warm best of 3 (s)", f"{r['assembly_s']:.3f}",
             "≤ 0.3" if size == "paper" else ""),
            (f"{p}: scikit-fem assembly, same mesh (s)", f"{r['skfem_assembly_s']:.2f}",
             f"ours ×{r['skfem_assembly_s'] / r['assembly_s']:.0f} faster (≥ 10)"),
            (f"{p}: K vs scikit-fem, max rel. difference", f"{r['K_vs_skfem_rel_diff']:.1e}", ""),
            (f"{p}: re-assembly K_ela, K_vis, M from partial matrices (s)", f"{r['reassembly_s']:.4f}", ""),
            (f"{p}: factorisation of S_ff (s)", f"{r['factorisation_s']:.3f}", ""),
            (f"{p}: contact flexibility W, {r['candidates']} columns (s)", f"{r['flexibility_s']:.2f}", ""),
            (f"{p}: one solve (s)", f"{r['solve_step_s']:.4f}", ""),
            (f"{p}: 0.1 s at dt = 1e-4 s, total (s)" + ("" if r["steps_run"] == 1000 else
                                                        f" [{r['steps_run']} steps run, scaled]"),
             f"{r['total_0.1s_s']:.1f}", ""),
            (f"{p}: floor = factorisation + the steps' solves (s)", f"{r['floor_0.1s_s']:.1f}",
             f"total/floor = {r['ratio_to_floor']:.2f} (≤ 1.5)"),
            (f"{p}: contact force at the end (N, push 608)", f"{r['contact_force_N']:.1f}", ""),
            (f"{p}: peak RSS (GB)", f"{r['peak_rss_GB']:.2f}", "≤ 12" if size == "10x" else ""),
            (f"{p}: {r['solver']}", "", ""),
        ]
    print("… standing on the default foot", file=sys.stderr, flush=True)
    rows += standing_rows(profile)
    beside = config.load_profile(profile).book.converged_profile
    if beside:
        rows += standing_rows(beside, chapters_from=profile)
    if profile == "paper":
        print("… the large-deformation solver: physiological standing, and beside FElupe", file=sys.stderr, flush=True)
        rows += bench_hyperelastic.rows()
        print("… the articulated foot", file=sys.stderr, flush=True)
        rows += bench_articulated.rows()
    print("… the surgical sweep", file=sys.stderr, flush=True)
    rows += bench_sweep.rows(profile, serial_too=True)
    sweep_profile = config.load_profile(profile).book.sweep_profile
    if sweep_profile and sweep_profile != profile:
        rows += bench_sweep.rows(sweep_profile)
    rows += book_rows(profile)
    rows.append(("this process: peak RSS (GB)", f"{_peak_rss_gb():.2f}", ""))
    width = max(len(r[0]) for r in rows)
    vwidth = max(len(r[1]) for r in rows)
    print(f"flatfoot benchmark (profile {profile}; {time.strftime('%Y-%m-%d %H:%M')})")
    print(f"{'step':<{width}}  {'value':>{vwidth}}  target / note")
    for label, value, target in rows:
        print(f"{label:<{width}}  {value:>{vwidth}}  {target}")
    return 0
