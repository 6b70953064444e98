"""Render a scene into the two LIGGGHTS 3.8 inputs of a heap-flow run.

Frame: x down the slope (periodic, length L), y normal to the bed (upwards; the box floor is y = 0),
z across the channel between the sidewalls at z = 0 and z = W (periodic when there are no walls).
Gravity is (0, −g, 0) while the pile settles and (sin θ, −cos θ, 0) g during the flow.

``prepare.in``: insert the particles in a tall region, settle them on a flat floor under normal
gravity, freeze the lowest ``geometry.base_thickness`` as the rough base, write ``pile.restart``.
``flow.in``: read the restart, tilt gravity, integrate the non-base particles, write the outputs the
scene asks for. Every command carries the scene field that calls for it in the comment above it; a
scene without wall friction renders no wall friction, without contact output no contact compute.
Only numbers and fixed keywords reach the inputs, never free text from the scene.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from dem_cases.scene import Scene
from dem_cases.sizing import PileSize, size_pile
from dem_cases.units import STANDARD_GRAVITY, DemUnits

from .timestep import stable_timestep

#: Solid fraction at which the particles are inserted: insert/pack cannot place more than about
#: 0.3 (LIGGGHTS.md), so the insertion region is made tall enough for this fraction.
INSERTION_PACKING = 0.2
#: Contact model and its integration, rendered for every scene (Hertz-Mindlin with history).
CONTACT_MODEL = "model hertz tangential history"

RESTART_FILE = "pile.restart"
FINAL_STATE_FILE = "state.restart"
#: the pile at the end of each flow chunk (chunk k: ``chunk_file(CHUNK_RESTART, k)``), which the next chunk
#: continues (numerics.max_flow_time); one file per chunk, so an interrupted chunk never spoils the one before
CHUNK_RESTART = "chunk.restart"
PARTICLE_DUMP = {"text": "particles.dump", "binary": "particles.bin"}
CONTACT_DUMP = "contacts.dump"
WALL_FORCE_FILE = "wall_forces.txt"
PARTICLE_COLUMNS = ("id", "type", "x", "y", "z", "vx", "vy", "vz", "omegax", "omegay", "omegaz", "radius",
                    "fx", "fy", "fz")
WALL_FORCE_COLUMNS = tuple(f"f_force_{w}[{i}]" for w in ("wall_lo", "wall_hi") for i in (1, 2, 3))
CONTACT_COLUMNS = ("x1", "y1", "z1", "x2", "y2", "z2", "id1", "id2", "periodic", "fx", "fy", "fz", "cx", "cy", "cz")


def _num(x: float) -> str:
    """A number as LIGGGHTS reads it: shortest round-trip form, never a string from the scene."""
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        raise TypeError(f"not a finite number: {x!r}")
    return repr(int(x)) if isinstance(x, int) else repr(float(x))


def _prime_seed(seed: int, offset: int) -> int:
    """LIGGGHTS wants distinct seeds that are primes > 10000: the first prime above
    10000 + 1000·seed + 100·offset (offsets 1 to 9 give distinct primes per seed: 1–3 the insertion,
    4–8 the size classes' templates)."""
    n = 10_000 + 1_000 * seed + 100 * offset
    while True:
        n += 1
        if all(n % p for p in range(2, int(n ** 0.5) + 1)):
            return n


@dataclass(frozen=True)
class RunPlan:
    """Everything resolved from a scene that the run and the analysis need (SI unless noted)."""

    scene_name: str
    scene_hash: str
    units: DemUnits
    pile: PileSize
    box: tuple  # (L, H, W) in m: x period, box height during insertion, z extent
    timestep: dict
    settle_steps: int
    flow_steps: int
    thermo_every: int
    snapshot_every: int | None
    snapshot_first_step: int | None
    particle_columns: tuple = ()
    files: dict = field(default_factory=dict)
    initial_state: str | None = None
    #: numerics.max_flow_time in steps (None: one flow stage of flow_steps) and numerics.target_stderr
    max_flow_steps: int | None = None
    target_stderr: float | None = None

    @property
    def time_unit_steps(self) -> float:
        """Steps per (d/g)^½."""
        return self.units.scale("time") / self.timestep["timestep"]

    def as_dict(self) -> dict:
        """The plan as plain data (lengths in m, the pile's depths in d).

        Returns
        -------
        dict
        """
        return {"scene": self.scene_name, "scene_hash": self.scene_hash,
                "diameter": self.units.diameter, "density": self.units.density, "gravity": self.units.gravity,
                "pile": {"depth_d": self.pile.depth, "particles": self.pile.particles, "source": self.pile.source,
                         "predicted_flowing_depth_d": self.pile.predicted_flowing_depth},
                "box_m": list(self.box), "timestep": self.timestep, "settle_steps": self.settle_steps,
                "flow_steps": self.flow_steps, "thermo_every": self.thermo_every,
                "snapshot_every": self.snapshot_every, "snapshot_first_step": self.snapshot_first_step,
                "particle_columns": list(self.particle_columns), "files": self.files,
                "initial_state": self.initial_state, "max_flow_steps": self.max_flow_steps,
                "target_stderr": self.target_stderr}


@dataclass(frozen=True)
class RenderedRun:
    """The plan and the inputs; ``prepare`` is None when the flow starts from a stored state."""

    plan: RunPlan
    prepare: str | None
    flow: str


def plan_run(scene: Scene) -> RunPlan:
    """Resolve a scene into its run plan.

    The pile's size, the box, the stable timestep (of the smallest particles at the first impacts after falling
    through the insertion region), the steps of each stage and the files written.

    Parameters
    ----------
    scene : Scene

    Returns
    -------
    RunPlan
    """
    units = DemUnits.of_scene(scene)
    d = units.diameter
    pile = size_pile(scene)
    geo, walls, num, out = (scene.values[s] for s in ("geometry", "sidewalls", "numerics", "outputs"))
    L, W = geo["length"] * d, walls["gap"] * d
    # Walls cut the usable width by a diameter (all_in keeps particles inside the region).
    usable_width = W - d if walls["kind"] != "none" else W
    insert_height = pile.particles * units.particle_volume * scene.mean_particle_volume / (
        INSERTION_PACKING * L * usable_width)
    box_height = insert_height + 2.0 * d
    # The fastest contacts are the first impacts after falling through the insertion region.
    impact = math.sqrt(2.0 * STANDARD_GRAVITY * box_height)
    mat = scene.values["material"]
    # the smallest particles have the shortest collisions
    dt = stable_timestep(d * min(scene.size_classes), mat["density"], mat["youngs_modulus"], mat["poisson_ratio"],
                         impact, num["timestep_fraction"])
    steps_per_unit = units.scale("time") / dt["timestep"]

    def steps(t):
        return max(1, round(t * steps_per_unit))

    thermo_every = steps(num["thermo_interval"])
    files = {"flow_input": "flow.in", "restart": RESTART_FILE, "flow_log": "log.flow"}
    if num["initial_state"] is None:  # a stored state replaces the preparation
        files.update(prepare_input="prepare.in", prepare_log="log.prepare")
    if out["final_state"]:
        files["final_state"] = FINAL_STATE_FILE
    snapshot_every = snapshot_first = None
    columns = ()
    if out["snapshots"]:
        columns = PARTICLE_COLUMNS + (WALL_FORCE_COLUMNS if out["wall_forces"] else ())
        snapshot_every = steps(out["snapshot_interval"])
        snapshot_first = round(out["snapshot_start"] * steps_per_unit)
        files["particles"] = PARTICLE_DUMP[out["snapshot_format"]]
        if out["contacts"]:
            files["contacts"] = CONTACT_DUMP
    if out["wall_forces"]:
        files["wall_forces"] = WALL_FORCE_FILE
    settle_steps = steps(num["settle_time"]) if num["initial_state"] is None else 0
    max_flow_steps = None
    if num["max_flow_time"] is not None:
        max_flow_steps = steps(num["max_flow_time"])
        files["chunk_restart"] = CHUNK_RESTART
    return RunPlan(scene.name, scene.scene_hash(), units, pile, (L, box_height, W), dt,
                   settle_steps, steps(num["flow_time"]), thermo_every,
                   snapshot_every, snapshot_first, columns, files, num["initial_state"], max_flow_steps,
                   num["target_stderr"])


def chunk_file(name: str, chunk: int) -> str:
    """The file of flow chunk ``chunk`` (1, 2, ...) for the first chunk's ``name``.

    The name itself for chunk 1, the chunk's number before the suffix after it (particles.bin → particles.2.bin).

    Parameters
    ----------
    name : str
    chunk : int

    Returns
    -------
    str
    """
    if chunk == 1:
        return name
    stem, dot, suffix = name.rpartition(".")
    return f"{stem}.{chunk}.{suffix}" if dot and stem else f"{name}.{chunk}"


#: LIGGGHTS 3.8 stops on a Young's modulus below this (SI) unless ``soft_particles yes`` is given.
SOFT_PARTICLES_BELOW = 5e6


def soft_particles(scene: Scene) -> list[str]:
    """The ``soft_particles yes`` a Young's modulus below ``SOFT_PARTICLES_BELOW`` needs, or nothing.

    Parameters
    ----------
    scene : Scene

    Returns
    -------
    list of str
        Input lines.
    """
    return (["# material.youngs_modulus < 5e6 Pa: LIGGGHTS refuses softer particles in SI units unless told",
             "soft_particles yes"] if scene["material.youngs_modulus"] < SOFT_PARTICLES_BELOW else [])


def _header(scene: Scene, plan: RunPlan, stage: str) -> list[str]:
    walls = scene["sidewalls.kind"]
    return [
        # no scene hash here: the preparation input must stay the same when only flow fields change,
        # so that a finished pile is reused (run.py)
        f"# surfaceflow: {stage} stage of scene {scene.name}",
        "# frame: x downslope (periodic), y normal to the bed, z across the channel; SI units",
        "atom_style granular",
        "atom_modify map array",
        "# sidewalls.kind=" + walls + (": z periodic" if walls == "none" else ": walls need a fixed z boundary")
        + "; y: fixed floor, shrink-wrapped top so no particle leaves through it",
        "boundary p fm " + ("p" if walls == "none" else "f"),
        "newton off",
        *soft_particles(scene),
        "communicate single vel yes",
        "units si",
        "# split the box along the periodic flow direction only (LIGGGHTS.md: the one split that scales)",
        "processors * 1 1",
    ]


def _materials(scene: Scene) -> list[str]:
    mat = scene.values["material"]
    has_walls = scene["sidewalls.kind"] != "none"
    n = 2 if has_walls else 1  # type 1 particles (and the floor), type 2 sidewalls

    def pair_matrix(particle, wall):
        values = [particle, wall, wall, particle] if has_walls else [particle]
        return " ".join(_num(v) for v in values)

    lines = [
        "# material.youngs_modulus, material.poisson_ratio" + (" (the sidewalls are of the same solid)" if has_walls else ""),
        f"fix m1 all property/global youngsModulus peratomtype {' '.join([_num(mat['youngs_modulus'])] * n)}",
        f"fix m2 all property/global poissonsRatio peratomtype {' '.join([_num(mat['poisson_ratio'])] * n)}",
        "# material.restitution" + (", sidewalls.restitution" if has_walls else ""),
        f"fix m3 all property/global coefficientRestitution peratomtypepair {n} "
        + pair_matrix(mat["restitution"], scene.wall_restitution),
        "# material.friction" + (f", sidewalls.kind={scene['sidewalls.kind']}"
                                 + (" (sidewalls.friction)" if scene.wall_friction > 0 else ": no friction at the walls")
                                 if has_walls else ""),
        f"fix m4 all property/global coefficientFriction peratomtypepair {n} "
        + pair_matrix(mat["friction"], scene.wall_friction),
    ]
    if scene.has_rolling_friction:
        own, wall = mat["rolling_friction"] is not None, scene["sidewalls.rolling_friction"] is not None
        note = ("material.rolling_friction, sidewalls.rolling_friction" if own and wall
                else "sidewalls.rolling_friction (the wall contacts only; particle pairs 0)" if wall
                else "material.rolling_friction" + (" (the walls too)" if has_walls else ""))
        lines += ["# " + note,
                  f"fix m5 all property/global coefficientRollingFriction peratomtypepair {n} "
                  + pair_matrix(mat["rolling_friction"] or 0.0, scene.wall_rolling_friction)]
    return lines


def contact_model(scene: Scene) -> str:
    """The pair and wall contact model of ``scene``.

    Hertz–Mindlin, with CDT rolling friction when any contact resists rolling.

    Parameters
    ----------
    scene : Scene

    Returns
    -------
    str
    """
    return CONTACT_MODEL + (" rolling_friction cdt" if scene.has_rolling_friction else "")


def _pair_and_neighbours(scene: Scene, plan: RunPlan, exclude_base: bool) -> list[str]:
    d = plan.units.diameter
    lines = [
        "# numerics.skin",
        f"neighbor {_num(scene['numerics.skin'] * d)} bin",
        "neigh_modify delay 0" + (" exclude group base base" if exclude_base else ""),
        *_materials(scene),
        "# the contact model (Hertz-Mindlin with tangential history)"
        + (" with rolling friction" if scene.has_rolling_friction else ""),
        f"pair_style gran {contact_model(scene)}",
        "pair_coeff * *",
        f"# numerics.timestep_fraction={_num(scene['numerics.timestep_fraction'])} of "
        f"min(Rayleigh {plan.timestep['rayleigh_time']:.4g} s, Hertz {plan.timestep['hertz_time']:.4g} s)",
        f"timestep {_num(plan.timestep['timestep'])}",
    ]
    return lines


def _sidewalls(scene: Scene, plan: RunPlan, store_force: bool) -> list[str]:
    if scene["sidewalls.kind"] == "none":
        return []
    W = plan.box[2]
    suffix = " store_force yes" if store_force else ""
    return [
        f"# sidewalls.kind={scene['sidewalls.kind']}, sidewalls.gap" + (" (outputs.wall_forces: store the force)" if store_force else ""),
        f"fix wall_lo all wall/gran {contact_model(scene)} primitive type 2 zplane 0.0{suffix}",
        f"fix wall_hi all wall/gran {contact_model(scene)} primitive type 2 zplane {_num(W)}{suffix}",
    ]


def _thermo(scene: Scene, plan: RunPlan, group: str, mean_velocity: bool) -> list[str]:
    columns = "step atoms ke" + (" v_vx" if mean_velocity else "") + " f_ts[1] f_ts[2]"
    # a hair above the chosen fraction, so that only a timestep larger than the one chosen fails
    frac = f"{scene['numerics.timestep_fraction'] * 1.0001:.6g}"
    lines = [
        "# numerics.timestep_fraction: LIGGGHTS checks the timestep at every thermo output and stops if it is exceeded",
        f"fix ts all check/timestep/gran {plan.thermo_every} {frac} {frac} error yes",
    ]
    if mean_velocity:
        lines += ["# steady-state detection: the mean downslope velocity of the flowing particles",
                  f"variable vx equal vcm({group},x)"]
    lines += [
        "# numerics.thermo_interval; lost particles stop the run (never ignored)",
        f"thermo_style custom {columns}",
        f"thermo {plan.thermo_every}",
        "thermo_modify lost error norm no flush yes",
    ]
    return lines


def _particle_templates(scene: Scene, d: float, seed: int) -> list[str]:
    """One particle template per size class of the scene, inserted in equal numbers."""
    classes = scene.size_classes
    density = _num(scene["material.density"])
    if len(classes) == 1:
        return ["# material.diameter, material.density, numerics.seed",
                f"fix template all particletemplate/sphere {_prime_seed(seed, 1)} atom_type 1 density constant "
                f"{density} radius constant {_num(0.5 * d)}",
                f"fix distribution all particledistribution/discrete {_prime_seed(seed, 2)} 1 template 1.0"]
    lines = [f"# material.diameter, material.size_spread={_num(scene['material.size_spread'])} ({len(classes)} equally "
             "numerous sizes), material.density, numerics.seed"]
    for k, x in enumerate(classes):
        lines.append(f"fix template{k + 1} all particletemplate/sphere {_prime_seed(seed, 4 + k)} atom_type 1 "
                     f"density constant {density} radius constant {_num(0.5 * d * x)}")
    weights = " ".join(f"template{k + 1} {_num(1.0 / len(classes))}" for k in range(len(classes)))
    lines.append(f"fix distribution all particledistribution/discrete/numberbased {_prime_seed(seed, 2)} "
                 f"{len(classes)} {weights}")
    return lines


def render_prepare(scene: Scene, plan: RunPlan) -> str:
    """The preparation stage's LIGGGHTS input: insert the pile and let it settle under normal gravity.

    Parameters
    ----------
    scene : Scene
    plan : RunPlan

    Returns
    -------
    str
    """
    d = plan.units.diameter
    L, H, W = plan.box
    has_walls = scene["sidewalls.kind"] != "none"
    # all_in: keep inserted spheres clear of the sidewalls
    margin = 0.5 * d * max(scene.size_classes) if has_walls else 0.0
    seed = scene["numerics.seed"]
    lines = _header(scene, plan, "preparation") + [
        f"region box block 0.0 {_num(L)} 0.0 {_num(H)} 0.0 {_num(W)} units box",
        f"create_box {2 if has_walls else 1} box",
        *_pair_and_neighbours(scene, plan, exclude_base=False),
        "# settling under normal gravity",
        f"fix gravity all gravity {_num(STANDARD_GRAVITY)} vector 0.0 -1.0 0.0",
        "# the flat floor that holds the pile while it settles (the base is frozen on it)",
        f"fix floor all wall/gran {contact_model(scene)} primitive type 1 yplane 0.0",
        *_sidewalls(scene, plan, store_force=False),
        *_particle_templates(scene, d, seed),
        f"# geometry: {plan.pile.particles} particles ({plan.pile.source} depth {plan.pile.depth:.4g} d), "
        f"inserted at solid fraction {INSERTION_PACKING}",
        f"region insertion block 0.0 {_num(L)} {_num(0.5 * d)} {_num(H - 0.5 * d)} {_num(margin)} {_num(W - margin)} units box",
        f"fix insert all insert/pack seed {_prime_seed(seed, 3)} distributiontemplate distribution maxattempt 1000 "
        "insert_every once overlapcheck yes all_in yes vel constant 0.0 0.0 0.0 region insertion "
        f"particles_in_region {plan.pile.particles}",
        "fix integrate all nve/sphere",
        *_thermo(scene, plan, "all", mean_velocity=False),
        "run 1",
        "unfix insert",
        "# numerics.settle_time",
        f"run {plan.settle_steps}",
        "# geometry.base_thickness: the lowest particles become the rough base, at rest",
        f"region base block INF INF INF {_num(scene['geometry.base_thickness'] * d)} INF INF units box",
        "group base region base",
        "group flow subtract all base",
        "velocity base set 0.0 0.0 0.0",
        "set group base omegax 0.0 omegay 0.0 omegaz 0.0",
        "reset_timestep 0",
        f"write_restart {RESTART_FILE}",
    ]
    return "\n".join(lines) + "\n"


def render_flow(scene: Scene, plan: RunPlan, chunk: int = 1, steps: int | None = None) -> str:
    """The flow stage's LIGGGHTS input.

    Parameters
    ----------
    scene : Scene
    plan : RunPlan
    chunk : int, optional
        With ``chunk`` > 1 a continuation (numerics.max_flow_time) from the previous chunk's pile, its step counter
        kept, its outputs in the chunk's own files.
    steps : int, optional
        The continuation's steps.

    Returns
    -------
    str
    """
    out = scene.values["outputs"]
    tan = scene.tan_theta
    sin_t, cos_t = tan / math.sqrt(1 + tan * tan), 1 / math.sqrt(1 + tan * tan)
    if chunk > 1:
        origin = [f"# numerics.max_flow_time: flow chunk {chunk}, continuing the pile the previous chunk left"]
        source = chunk_file(CHUNK_RESTART, chunk - 1)
    else:
        origin = ([f"# numerics.initial_state: the stored flowing pile {plan.initial_state!r}, copied to "
                   f"{RESTART_FILE}"] if plan.initial_state is not None else [])
        source = RESTART_FILE
    lines = _header(scene, plan, "flow") + origin + [
        f"read_restart {source}",
        *_pair_and_neighbours(scene, plan, exclude_base=True),
        f"# inclination: tan(theta) = {tan:.6g}, gravity (sin, -cos, 0) g",
        f"fix gravity all gravity {_num(STANDARD_GRAVITY)} vector {_num(sin_t)} {_num(-cos_t)} 0.0",
        *_sidewalls(scene, plan, store_force=out["wall_forces"]),
        "# the base stays frozen: only the flowing particles are integrated",
        "fix integrate flow nve/sphere",
        *_thermo(scene, plan, "flow", mean_velocity=True),
    ]
    if out["snapshots"] and out["contacts"]:
        lines += ["# outputs.contacts (defined before the first run, as LIGGGHTS requires)",
                  "compute contacts all pair/gran/local pos id force contactPoint"]
    if out["wall_forces"]:
        lines += [
            "# outputs.wall_forces: total force of each sidewall on the particles, every thermo interval",
            "compute wall_lo_force all reduce sum " + " ".join(WALL_FORCE_COLUMNS[:3]),
            "compute wall_hi_force all reduce sum " + " ".join(WALL_FORCE_COLUMNS[3:]),
            f"fix wall_forces all ave/time {plan.thermo_every} 1 {plan.thermo_every} c_wall_lo_force[1] "
            "c_wall_lo_force[2] c_wall_lo_force[3] c_wall_hi_force[1] c_wall_hi_force[2] c_wall_hi_force[3] "
            f"file {chunk_file(WALL_FORCE_FILE, chunk)}",
        ]
    total = plan.flow_steps if chunk == 1 else steps
    if out["snapshots"]:
        first = plan.snapshot_first_step if chunk == 1 else 0
        if first:
            lines += ["# outputs.snapshot_start: flow before the first snapshot", f"run {first}"]
        lines += [f"# outputs.snapshots ({out['snapshot_format']}), outputs.snapshot_interval"
                  + (" (outputs.wall_forces: with the wall force on each particle)" if out["wall_forces"] else ""),
                  f"dump particles all custom {plan.snapshot_every} {chunk_file(plan.files['particles'], chunk)} "
                  + " ".join(plan.particle_columns),
                  "dump_modify particles sort id"]
        if out["contacts"]:
            entries = " ".join(f"c_contacts[{i}]" for i in range(1, len(CONTACT_COLUMNS) + 1))
            lines += ["# outputs.contacts: " + " ".join(CONTACT_COLUMNS),
                      f"dump contacts all local {plan.snapshot_every} {chunk_file(CONTACT_DUMP, chunk)} {entries}"]
        lines += ["# numerics.flow_time", f"run {total - (first or 0)}"]
    else:
        lines += ["# numerics.flow_time", f"run {total}"]
    if plan.max_flow_steps is not None:
        lines += ["# numerics.max_flow_time: the pile the next chunk would continue", f"write_restart {chunk_file(CHUNK_RESTART, chunk)}"]
    if out["final_state"]:
        lines += ["# outputs.final_state: the flowing pile at the end, its step counter reset (a stored initial state)",
                  "reset_timestep 0", f"write_restart {FINAL_STATE_FILE}"]
    return "\n".join(lines) + "\n"


def render(scene: Scene) -> RenderedRun:
    """Resolve and render a scene: the run plan and the two inputs.

    Parameters
    ----------
    scene : Scene

    Returns
    -------
    RenderedRun
        No preparation input where the scene starts from a stored state.
    """
    plan = plan_run(scene)
    prepare = render_prepare(scene, plan) if plan.initial_state is None else None
    return RenderedRun(plan, prepare, render_flow(scene, plan))
