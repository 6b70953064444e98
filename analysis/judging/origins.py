"""Where each of the theory's inputs came from, and what the theory's refusal of one means.

A comparison's inputs (:class:`analysis.records.Parameter`) name their source: given by the user, measured in
the DEM, mapped from the particles' collisions, the scene's. The theory refuses a value outside
:data:`surfaceflow.parameters.RANGES` (e outside (0, 1), α at or above k(e)); that refusal is worded here by
the origin of the input it is about (:func:`surfaceflow.infra.errors.out_of_range`): the user's own input as
their field (the command line puts its flag in), a measured or mapped one as a finding about the flow, said
with what it means, a scene's as its scene key (docs/decisions/0024-measured-inputs-outside-the-range.md).
"""
from __future__ import annotations

from surfaceflow.analytical import NoDenseLayer
from surfaceflow.infra.errors import INPUT, INTERNAL, MEASURED, SCENE, SYMBOLS, InvalidParameter, check_real
from surfaceflow.parameters import RANGES, check_input

from ..records import Parameter

#: the origin of an input by how its source starts, and what a refusal calls it (``source`` of ``out_of_range``)
SOURCES = (("given", INPUT, ""), ("measured", MEASURED, "measured"), ("mapping", MEASURED, "mapped"),
           ("scene", SCENE, ""))
#: the scene key of each value compare takes from the scene
SCENE_KEYS = {"mu_w": "sidewalls.friction", "W": "sidewalls.gap", "tan_theta": "inclination.tan_theta",
              "e_n": "material.restitution", "friction": "material.friction"}
#: what a measured input below the theory's range means for the flow (any other: the theory does not apply)
BELOW = {"mu_w": "the walls carry no shear where they slide, so the theory's wall term does not apply",
         "alpha": "the bed carries no shear, so the theory's bed condition does not apply"}
ELSE = "the theory does not apply to this flow"
NO_DENSE_LAYER = ("the bed's stress ratio reaches the top of the dense layer's, k(e): no dense layer exists, so the "
                  "theory does not apply")
#: the origin of each value the restitution mapping checks (:func:`surfaceflow.restitution.effective_restitution`)
MAPPING_ORIGINS = {"e": (MEASURED, "mapped"), "beta0": (MEASURED, "measured"),
                   "e_n": (SCENE, SCENE_KEYS["e_n"]), "friction": (SCENE, SCENE_KEYS["friction"])}


def origin(name: str, parameter: Parameter | None) -> tuple[str, str]:
    """The origin of the input ``name`` and what a refusal calls it.

    Parameters
    ----------
    name : str
        The input's name in :class:`surfaceflow.parameters.TheoryParameters`.
    parameter : Parameter or None
        The input with its source; None for a value compare takes from the scene without a ``Parameter``
        (W, tan θ: the keys of ``SCENE_KEYS``; any other name is the caller's own argument).

    Returns
    -------
    tuple of str
        (one of :data:`surfaceflow.infra.errors.ORIGINS`, the ``source`` for
        :func:`surfaceflow.infra.errors.out_of_range`): given → the user's input; measured, mapped and the
        scene's as such; any other source (a reference value, a fit) is the library's own step, named by it.
    """
    if parameter is None:
        return (SCENE, SCENE_KEYS[name]) if name in SCENE_KEYS else (INPUT, "")
    for start, where, source in SOURCES:
        if parameter.source.startswith(start):
            return where, SCENE_KEYS.get(name, name) if where == SCENE else source
    return INTERNAL, parameter.source


def _called(name: str, parameter: Parameter | None) -> str:
    """The input as a sentence names it: "the given e = 0.9", "the mapped e = 0.6"."""
    where, source = origin(name, parameter)
    how = {INPUT: "given", SCENE: f"scene's {source}", MEASURED: source, INTERNAL: "default"}[where]
    value = "none" if parameter is None or parameter.value is None else f"{parameter.value:.3g}"
    return f"the {how} {SYMBOLS.get(name, name)} = {value}"


def not_applicable(inputs: dict[str, Parameter], exc: InvalidParameter) -> str:
    """Why the theory was not solved for ``inputs``, from its refusal ``exc``, worded by the refused input's
    origin.

    Parameters
    ----------
    inputs : dict of str to Parameter
        The theory's e, alpha, c and mu_w.
    exc : InvalidParameter
        The refusal of :class:`surfaceflow.parameters.TheoryParameters`, of the analytical solution (e.g.
        :class:`surfaceflow.analytical.NoDenseLayer`) or of a missing input.

    Returns
    -------
    str
        One line. A missing input: "no μ_w: <its source>"; the user's own input: the refusal as it is (naming
        their field); a measured or mapped input: "the measured μ_w = -0.000112 is outside the theory's range
        [...]: <what it means>"; α ≥ k(e): the input at fault by origin, α before e when α was measured; a
        refusal already worded for another origin (an internal step): as it is.
    """
    if exc.origin != INPUT:
        return str(exc)
    if isinstance(exc, NoDenseLayer):
        return _no_dense_layer(inputs, exc)
    given = inputs.get(exc.name)
    if given is not None and given.value is None:
        return f"no {SYMBOLS.get(exc.name, exc.name)}: {given.source}"
    where, source = origin(exc.name, given)
    if where == INPUT:
        return str(exc)
    if where != MEASURED:
        return str(exc.of(where, source))
    low = RANGES.get(exc.name, (None,))[0]
    below = low is not None and isinstance(exc.value, (int, float)) and exc.value < low
    return str(exc.of(where, source, BELOW.get(exc.name, ELSE) if below else ELSE))


def _no_dense_layer(inputs: dict[str, Parameter], exc: NoDenseLayer) -> str:
    """α ≥ k(e) worded for the input at fault: a measured (or the scene's) α as α above the k of e; else e, by
    its origin; the user's α and e as the refusal is (their e, for their α)."""
    alpha, e = inputs.get("alpha"), inputs.get("e")
    alpha_origin, alpha_source = origin("alpha", alpha)
    e_origin, e_source = origin("e", e)
    if alpha_origin not in (INPUT, INTERNAL):
        allowed = f"[{RANGES['alpha'][0]:g}, k(e)), k(e) = {exc.k:.3g} for {_called('e', e)}"
        return str(InvalidParameter("alpha", exc.alpha, allowed, NO_DENSE_LAYER, alpha_origin, alpha_source))
    if e_origin not in (INPUT, INTERNAL):
        return str(exc.of(e_origin, e_source, f"k(e) = {exc.k:.3g} is at or below {_called('alpha', alpha)}: "
                                              "no dense layer exists, so the theory does not apply"))
    return str(exc)


def outside_range(inputs: dict[str, Parameter], names=("e", "alpha", "c", "mu_w")) -> str | None:
    """Why one of the inputs ``names`` has no value or one outside its own range.

    Worded by its origin (:func:`not_applicable`); α ≥ k(e) is a relation of two inputs, not checked.

    Parameters
    ----------
    inputs : dict of str to Parameter
    names : sequence of str, optional

    Returns
    -------
    str or None
        None when each is inside.
    """
    for name in names:
        value = inputs[name].value
        try:
            if value is None:
                raise InvalidParameter(name, None, "a value", inputs[name].source)
            if name == "e":
                check_real("e", value, 0.0, 1.0)
            else:
                check_input(name, value)
        except InvalidParameter as exc:
            return not_applicable(inputs, exc)
    return None


def mapping_refusal(exc: InvalidParameter) -> str:
    """The restitution mapping's refusal as compare met it.

    From :func:`surfaceflow.restitution.effective_restitution`: the mapped e, the measured β₀ or the scene's material by
    origin; a missing β₀ as missing.

    Parameters
    ----------
    exc : InvalidParameter

    Returns
    -------
    str
    """
    where, source = MAPPING_ORIGINS.get(exc.name, (INPUT, ""))
    if where == INPUT:
        return str(exc)
    if exc.value is None:
        return f"no {source} {SYMBOLS.get(exc.name, exc.name)}: {exc.why or exc.allowed}"
    return str(exc.of(where, source))
