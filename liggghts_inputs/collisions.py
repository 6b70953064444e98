"""Binary collisions in LIGGGHTS with a scene's own contact model and materials: what restitution do
its particles really have?

One LIGGGHTS run holds every impact at once, far enough apart not to meet: pairs of the scene's
particles meeting head on with relative speed v at impact angle γ (tan γ = |g_t|/|g_n|, the ratio of
the tangential to the normal relative velocity of the contact point before impact), and, when the
scene has sidewalls, single particles hitting a sidewall (type 2, the scene's wall friction and
restitution) the same way. Gravity is off; every particle starts at rest in rotation, a hair
(``GAP`` d) from contact, and the run lasts until the slowest contact has certainly ended.

From the velocities and spins after impact: the normal restitution e_n = −g′_n/g_n and the
tangential restitution β = −g′_t/g_t of the contact point, with g = v₁ − v₂ + R(ω₁ + ω₂) × n for a
pair (n from 1 to 2 at impact) and g = v + R ω × n for a wall impact (n towards the wall); the classic
Maw–Barber–Fawcett / Foerster et al. (1994) plot of β against ψ = tan γ. Walton's model reads it: β = β₀
while the contact sticks, β = −1 + (1 + e_n)(1 + 1/K) μ/ψ with K = 2/5 (solid spheres) while it slides;
so ``beta0`` is the mean β of the near-normal impacts (ψ ≤ ``STICKING_PSI``) and ``sliding_friction``
the μ that the sliding branch (β < β₀ − 0.1) gives, μ = (1 + β) ψ / (3.5 (1 + e_n)). Restitutions are
measured against the normal at impact; the line of centres of two soft spheres turns by about their
overlap over d while they touch, so for pairs β and, at grazing impacts, e_n carry an error of that
order (a frictionless pair gives β = −1.01 to −1.03 at 5 × 10⁶ Pa; a flat wall exactly −1).
"""
from __future__ import annotations

import math
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dem_cases.scene import Scene
from dem_cases.units import DemUnits
from surfaceflow.infra.errors import InputError
from surfaceflow.infra.files import directory_lock, write_text_atomic
from surfaceflow.infra.plotting import new_figure, save_figure
from surfaceflow.infra.records import Record

from .render import _materials, _num, contact_model, soft_particles
from .run import liggghts_command
from .thermo import failure_reason, liggghts_version
from .timestep import hertz_time, stable_timestep

#: impact speeds |g| in (g d)^½ and impact angles γ in degrees
SPEEDS = (0.5, 2.0)
ANGLES = (0.0, 2.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0, 45.0, 50.0, 55.0, 60.0, 65.0, 70.0, 75.0, 80.0, 85.0)
#: surface gap at the start, in d
GAP = 1e-3
#: spacing of the impacts in d (none reaches another)
SPACING = 4.0
#: the near-normal impacts whose mean β is β₀
STICKING_PSI = 0.2
#: the rotational inertia factor of a solid sphere, I = K m R²
K_SPHERE = 0.4


@dataclass(frozen=True)
class Impact(Record):
    """One collision: ``kind`` pair | wall, impact speed (g d)^½, angle γ (deg), ψ = tan γ, and the
    normal and tangential restitution of the contact point."""

    kind: str
    speed: float
    angle: float
    psi: float
    normal_restitution: float
    tangential_restitution: float | None


@dataclass(frozen=True)
class CollisionRecord(Record):
    """``collisions.json``: every impact, and per kind (``pair``, ``wall``) the summary of
    :func:`summarise`: e_n at normal incidence, β₀, the sliding friction seen and the set values."""

    LAYOUT = "surfaceflow.collisions"
    LAYOUT_VERSION = 1

    scene: str
    scene_hash: str
    impacts: list[Impact]
    summary: dict
    timestep: float
    steps: int
    liggghts_version: str | None = None
    notes: list[str] = field(default_factory=list)

    def beta0(self, kind: str = "pair") -> float:
        """The measured β₀ of the ``kind`` impacts.

        Parameters
        ----------
        kind : str, optional
            "pair" or "wall".

        Returns
        -------
        float
        """
        return self.summary[kind]["beta0"]


def _impacts(has_walls: bool) -> list[tuple[str, float, float]]:
    kinds = ("pair", "wall") if has_walls else ("pair",)
    return [(k, v, a) for k in kinds for v in SPEEDS for a in ANGLES]


def render_collisions(scene: Scene) -> tuple[str, dict]:
    """The LIGGGHTS input of every impact of :func:`_impacts`, and its plan.

    Positions in SI; the impacts are laid out along y, SPACING d apart.

    Parameters
    ----------
    scene : Scene

    Returns
    -------
    text : str
        The LIGGGHTS input.
    plan : dict
        Impacts, particle ids, timestep, steps.
    """
    units = DemUnits.of_scene(scene)
    d, r = units.diameter, 0.5 * units.diameter
    mat = scene.values["material"]
    has_walls = scene["sidewalls.kind"] != "none"
    impacts = _impacts(has_walls)
    v_unit = units.scale("velocity")
    fastest = max(SPEEDS) * v_unit
    slowest_normal = min(SPEEDS) * v_unit * math.cos(math.radians(max(ANGLES)))
    dt = stable_timestep(d, mat["density"], mat["youngs_modulus"], mat["poisson_ratio"], fastest, 0.05)["timestep"]
    # the slowest contact: reach it across the gap, then at most a few of its Hertz times
    duration = GAP * d / slowest_normal + 4.0 * hertz_time(d, mat["density"], mat["youngs_modulus"],
                                                          mat["poisson_ratio"], slowest_normal)
    steps = int(math.ceil(duration / dt))
    length_y = SPACING * d * (len(impacts) + 1)
    z_pair = 3.0 * d
    lines = [f"# surfaceflow: binary collisions of scene {scene.name} (its contact model and materials)",
             "atom_style granular", "atom_modify map array", "boundary f f f", "newton off", *soft_particles(scene),
             "communicate single vel yes", "units si",
             f"region box block {_num(-2 * d)} {_num(2 * d)} 0.0 {_num(length_y)} 0.0 {_num(6 * d)} units box",
             f"create_box {2 if has_walls else 1} box", f"neighbor {_num(0.25 * d)} bin", "neigh_modify delay 0",
             *_materials(scene), f"pair_style gran {contact_model(scene)}", "pair_coeff * *",
             f"timestep {_num(dt)}"]
    if has_walls:
        lines += ["# a sidewall (type 2) at z = 0 for the wall impacts",
                  f"fix wall all wall/gran {contact_model(scene)} primitive type 2 zplane 0.0"]
    atoms, velocities, ids = [], [], []
    for k, (kind, speed, angle) in enumerate(impacts):
        y = SPACING * d * (k + 1)
        g = speed * v_unit
        gn, gt = g * math.cos(math.radians(angle)), g * math.sin(math.radians(angle))
        if kind == "pair":  # along x (normal) with tangential relative velocity along z
            x0 = r + 0.5 * GAP * d
            atoms += [(-x0, y, z_pair), (x0, y, z_pair)]
            velocities += [(gn / 2, 0.0, gt / 2), (-gn / 2, 0.0, -gt / 2)]
            ids.append((len(atoms) - 1, len(atoms)))
        else:  # towards the wall at z = 0 (normal −z), sliding along x
            atoms.append((0.0, y, r + GAP * d))
            velocities.append((gt, 0.0, -gn))
            ids.append((len(atoms), None))
    lines += [f"create_atoms 1 single {_num(x)} {_num(y)} {_num(z)} units box" for x, y, z in atoms]
    lines += [f"set atom * diameter {_num(d)} density {_num(mat['density'])}"]
    lines += [f"set atom {i + 1} vx {_num(vx)} vy {_num(vy)} vz {_num(vz)}" for i, (vx, vy, vz) in enumerate(velocities)]
    lines += ["fix integrate all nve/sphere", f"run {steps}",
              "dump after all custom 1 collisions.dump id x y z vx vy vz omegax omegay omegaz", "run 0"]
    plan = {"impacts": impacts, "ids": ids, "timestep": dt, "steps": steps, "radius": r, "velocity_scale": v_unit}
    return "\n".join(lines) + "\n", plan


def measure_impacts(state: dict[int, np.ndarray], plan: dict) -> list[Impact]:
    """The restitutions of every impact from the final state.

    Parameters
    ----------
    state : dict of int to numpy.ndarray
        Atom id → (x, y, z, vx, vy, vz, ωx, ωy, ωz), SI.
    plan : dict
        The plan of :func:`render_collisions`.

    Returns
    -------
    list of Impact
    """
    r, v_unit = plan["radius"], plan["velocity_scale"]
    out = []
    for (kind, speed, angle), (i, j) in zip(plan["impacts"], plan["ids"]):
        g0 = speed * v_unit
        gn0, gt0 = g0 * math.cos(math.radians(angle)), g0 * math.sin(math.radians(angle))
        a = state[i]
        if kind == "pair":  # the normal of the impact (the particles move apart along other lines afterwards)
            b = state[j]
            n = np.array([1.0, 0.0, 0.0])
            g = a[3:6] - b[3:6] + r * np.cross(a[6:9] + b[6:9], n)
            tangent = np.array([0.0, 0.0, 1.0])
        else:
            n = np.array([0.0, 0.0, -1.0])
            g = a[3:6] + r * np.cross(a[6:9], n)
            tangent = np.array([1.0, 0.0, 0.0])
        g_n = float(g @ n)
        g_t = float((g - g_n * n) @ tangent)
        out.append(Impact(kind=kind, speed=speed, angle=angle, psi=math.tan(math.radians(angle)),
                          normal_restitution=-g_n / gn0, tangential_restitution=-g_t / gt0 if gt0 > 0 else None))
    return out


def summarise(impacts: list[Impact], restitution: float, friction: float) -> dict:
    """The measured restitutions and friction of a set of impacts, and the values the scene set.

    Parameters
    ----------
    impacts : list of Impact
    restitution : float
        The scene's restitution.
    friction : float
        The scene's friction.

    Returns
    -------
    dict
        e_n (mean over the normal impacts), β₀ (mean β with ψ ≤ STICKING_PSI), the sliding friction (median of
        μ = (1 + β) ψ / ((1 + e_n)(1 + 1/K)) over impacts that slide, β < β₀ − 0.1; None if none does) and ``set``.
    """
    normal = [i.normal_restitution for i in impacts if i.angle == 0.0]
    e_n = float(np.mean(normal))
    sticking = [i.tangential_restitution for i in impacts if i.tangential_restitution is not None and i.psi <= STICKING_PSI]
    beta0 = float(np.mean(sticking))
    sliding = [(1 + i.tangential_restitution) * i.psi / ((1 + e_n) * (1 + 1 / K_SPHERE)) for i in impacts
               if i.tangential_restitution is not None and i.tangential_restitution < beta0 - 0.1]
    return {"normal_restitution": e_n, "beta0": beta0,
            "sliding_friction": float(np.median(sliding)) if sliding else None,
            "set": {"restitution": restitution, "friction": friction}}


def _final_state(dump_text: str) -> dict[int, np.ndarray]:
    body = dump_text.split("ITEM: ATOMS")[-1].splitlines()[1:]
    rows = np.array([[float(v) for v in line.split()] for line in body if line.strip()])
    return {int(row[0]): row[1:] for row in rows}


def run_collisions(scene: Scene, out_dir) -> CollisionRecord:
    """Render and run the impacts of ``scene`` in ``out_dir`` (serial LIGGGHTS, seconds).

    Writes ``collisions.json`` (and ``collisions.png``, β against ψ).

    Parameters
    ----------
    scene : Scene
    out_dir : str or path-like

    Returns
    -------
    CollisionRecord

    Raises
    ------
    InputError
        Where the directory is in use, or the collision run failed.
    """
    out = Path(out_dir)
    command = liggghts_command(1, "collisions.in", "log.collisions")
    with directory_lock(out):
        text, plan = render_collisions(scene)
        write_text_atomic(out / "collisions.in", text)
        done = subprocess.run(command, cwd=out, capture_output=True, text=True)
        log = (out / "log.collisions").read_text(errors="replace") if (out / "log.collisions").exists() else ""
        reason = failure_reason(log) or failure_reason(done.stdout)
        if done.returncode != 0 or reason or not (out / "collisions.dump").exists():
            raise InputError(f"the collision run failed: {reason or f'LIGGGHTS exited with status {done.returncode}'} "
                             f"(see {out}/log.collisions)")
        impacts = measure_impacts(_final_state((out / "collisions.dump").read_text()), plan)
        summary = {"pair": summarise([i for i in impacts if i.kind == "pair"], scene["material.restitution"],
                                     scene["material.friction"])}
        if any(i.kind == "wall" for i in impacts):
            summary["wall"] = summarise([i for i in impacts if i.kind == "wall"], scene.wall_restitution,
                                        scene.wall_friction)
        record = CollisionRecord(scene=scene.name, scene_hash=scene.scene_hash(), impacts=impacts, summary=summary,
                                 timestep=plan["timestep"], steps=plan["steps"], liggghts_version=liggghts_version(log))
        record.write(out / COLLISIONS_FILE)
        save_figure(collision_figure(record), out / "collisions.png")
    return record


COLLISIONS_FILE = "collisions.json"
#: the directory of the collisions beside a verify's profiles (``DIR/collide/collisions.json``)
COLLIDE_DIR = "collide"


def collision_figure(record: CollisionRecord):
    """β against ψ per kind, with Walton's model from the measured e_n, β₀ and the set friction.

    Parameters
    ----------
    record : CollisionRecord

    Returns
    -------
    matplotlib.figure.Figure
    """
    kinds = list(record.summary)
    fig, axes = new_figure(1, len(kinds), figsize=(5.2 * len(kinds), 4.2), squeeze=False)
    for ax, kind in zip(axes[0], kinds):
        s = record.summary[kind]
        pts = [i for i in record.impacts if i.kind == kind and i.tangential_restitution is not None]
        for speed, marker in zip(SPEEDS, "os"):
            sel = [i for i in pts if i.speed == speed]
            ax.plot([i.psi for i in sel], [i.tangential_restitution for i in sel], marker, ms=4, ls="none",
                    label=f"LIGGGHTS, |g| = {speed:g} (g d)$^{{1/2}}$")
        psi = np.linspace(1e-3, max(i.psi for i in pts), 400)
        mu = s["set"]["friction"]
        walton = np.minimum(s["beta0"], -1 + (1 + s["normal_restitution"]) * (1 + 1 / K_SPHERE) * mu / psi)
        ax.plot(psi, walton, "k-", lw=1, label=f"Walton: β₀ = {s['beta0']:.2f}, μ = {mu:g}")
        ax.axhline(-1, color="0.6", lw=0.8)
        ax.set_xscale("log")
        ax.set_ylim(-1.1, 1.0)
        ax.set_xlabel("ψ = |g_t| / |g_n| before impact")
        ax.set_ylabel("β = −g′_t / g_t")
        ax.set_title(f"{kind} impacts: e_n = {s['normal_restitution']:.3f}", fontsize=9)
        ax.legend(fontsize=7)
    return fig


def collision_record(profiles, collisions=None) -> CollisionRecord | None:
    """The collision record for studying a profile file on its own.

    Compare, closures, wall-law and a replica judged again map e as verify did: the file ``collisions`` names, or else
    verify's ``collide/collisions.json`` beside the profiles.

    Parameters
    ----------
    profiles : str or path-like
        The profile file.
    collisions : str or path-like, optional

    Returns
    -------
    CollisionRecord or None
        None where there is none.
    """
    path = Path(collisions) if collisions else Path(profiles).parent / COLLIDE_DIR / COLLISIONS_FILE
    if collisions is None and not path.exists():
        return None
    return CollisionRecord.read(path)
