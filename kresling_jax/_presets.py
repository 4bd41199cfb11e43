"""The preset scenes as plain data (no jax: `kresling scenes` lists them without importing it).

`kresling_jax.scenes` builds `Scene`s from these specifications (`scenes.get_scene`); every key
is a TOML scene key (`scenes.load_scene`). Every preset uses the default conventions
(`PRESET_CONVENTIONS`, docs/model.md, "Conventions") unless its specification says otherwise.
"""

from __future__ import annotations

DEFAULT_SCENE = "fig10a"

# The conventions the paper leaves open, as every preset takes them (docs/model.md,
# "Conventions"); the convention study (docs/conventions.md) varies each of them.
PRESET_CONVENTIONS = (
    "chirality same for every module; damping rule critical (ζ = a0/√n); initial state "
    "min_energy (each module at its minimum-energy twist, at rest); panel contact on "
    "(k_c = 100, t0 = 0.02; off in fig9-bare); disk inertia; kicks in the space frame"
)

# --------------------------------------------------------------------------------------------
# Presets: the paper's dynamic scenes (docs/model.md, "The paper's scenes") and a few of our own
# --------------------------------------------------------------------------------------------

# Physical panels cannot interpenetrate: every paper preset carries the panel-contact term
# (inactive until a module is thinner than t0; see fig9-bare for the bare truss model).
_CONTACT = dict(contact_stiffness=100.0, thickness=0.02)
_PAPER = dict(modules=4, n=8, R0=0.917, t1=400.0, settle_tol=1e-6, **_CONTACT)
PRESETS: dict[str, dict] = {
    "fig9": dict(_PAPER, delta0_deg=22.0, compression=0.4, description=(
        "4 modules, δ0 = 22° (monostable), each compressed to 40 % at its min-energy twist, "
        "released from rest; critical damping (the paper's Fig. 9)")),
    "fig10a": dict(_PAPER, delta0_deg=55.0, compression=0.225, description=(
        "4 modules, δ0 = 55° (bistable), compressed to 22.5 %, released from rest "
        "(the paper's Fig. 10)")),
    "fig10b": dict(_PAPER, delta0_deg=55.0, compression=0.25, description=(
        "4 modules, δ0 = 55°, compressed to 25 %, released from rest (the paper's Fig. 10)")),
    "fig10c": dict(_PAPER, delta0_deg=55.0, compression=0.225, damping_scale=0.5,
                   description=("4 modules, δ0 = 55°, compressed to 22.5 %, damping halved "
                                "(ζ = a0/(2√n)) (the paper's Fig. 10)")),
    "fig12a": dict(_PAPER, delta0_deg=55.0, compression=0.225,
                   kicks=[dict(panel=4, velocity=[0.0, 0.0, 0.1], omega=[0.0, 0.3, 0.0])],
                   description=("fig10a with an off-axis kick of the top panel: "
                                "ṗ3 = 0.1, ω2 = 0.3 (the paper's Fig. 12)")),
    "fig12b": dict(_PAPER, delta0_deg=55.0, compression=0.225,
                   kicks=[dict(panel=4, velocity=[0.0, 0.0, 0.1], omega=[0.0, 0.4, 0.0])],
                   description=("fig10a with a larger kick of the top panel: "
                                "ṗ3 = 0.1, ω2 = 0.4 (the paper's Fig. 12)")),
    "fig12c": dict(_PAPER, delta0_deg=55.0, compression=0.225,
                   defects=[dict(module=m, family="vertical", trusses=[1, 2], stiffness=0.5,
                                 damping=0.5) for m in range(1, 5)],
                   description=("fig10a, no kick, vertical trusses 1 and 2 (one side) of every "
                                "module at 50 % stiffness and damping (the paper's Fig. 12; the "
                                "damaged side runs the height of the tube: our choice)")),
    "single55": dict(_PAPER, modules=1, delta0_deg=55.0, compression=0.225,
                     description="one module, δ0 = 55°, compressed to 22.5 %, released"),
    "fig9-bare": dict(_PAPER, delta0_deg=22.0, compression=0.4, contact_stiffness=0.0,
                      description=("fig9 on the bare truss model (no panel contact): a module "
                                   "passes through the flat state and is flagged as inverted")),
    # Loads (docs/model.md, "External loads"): our scenes, not the paper's.
    "boom-payload": dict(_PAPER, delta0_deg=22.0, compression=0.5, gravity=0.003,
                         payload_mass=1.0, t1=800.0, description=(
                             "4 modules, δ0 = 22° (monostable), compressed to 50 %, released "
                             "under gravity g = 0.003 with a payload m_p = 1 on the top panel: "
                             "the boom deploys and settles a little below its stress-free "
                             "height")),
    # Driven at its base, it never comes to rest: no steady-state stop. The base motion is
    # switched on over 600 time units (a few periods of the lowest mode, 2π/0.027 = 230), so
    # that the start-up transient of this lightly damped, soft module stays small.
    "isolator": dict({k: v for k, v in _PAPER.items() if k != "settle_tol"}, modules=1,
                     delta0_deg=65.0, compression=1.0, damping_scale=0.2, payload_mass=1.0,
                     t1=1200.0, num_saves=1201,
                     base_motion=dict(amplitude=0.01, frequency=0.3, ramp_time=600.0),
                     description=(
                         "one module, δ0 = 65° (near the zero-stiffness point π/2 − π/n = "
                         "67.5°), payload m_p = 1, damping scale 0.2, its base driven along "
                         "E3 with amplitude 0.01 at Ω = 0.3, eleven times its axial natural "
                         "frequency (switched on over 600 time units): about a quarter of the "
                         "base motion reaches the payload")),
}


# What the paper reports for its chain scenes (docs/paper.md, docs/conventions.md): modules
# deployed of four (None: "not all"), and the outcome in words. Checks, never targets.
PAPER_OUTCOMES: dict[str, tuple[int | None, str]] = {
    "fig9": (4, "all four deploy"),
    "fig10a": (4, "all four deploy"),
    "fig10b": (3, "three deploy, one module stays compressed"),
    "fig10c": (3, "three deploy, the first layer snaps back"),
    "fig12a": (4, "all four deploy"),
    "fig12b": (1, "one deploys, three stay compressed"),
    "fig12c": (None, "not all deploy"),
}


def list_scenes() -> dict[str, str]:
    """Preset names and their one-line descriptions."""
    return {name: spec["description"] for name, spec in PRESETS.items()}
