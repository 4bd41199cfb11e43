"""The library's errors in the command line's words.

A function of `kresling_jax` names its arguments as Python does (``t_max``, ``out_dir``,
``model='axial'``); a command passes them from its options. `in_option_words` rewrites the
message of an error that reaches the user through ``kresling CMD: error: ...`` with the
command's option names (``--t-max``, ``--out``, ``--model axial``); the library keeps speaking
Python.
"""

from __future__ import annotations

import re

# Per command: the Python arguments whose names its errors may carry, and the option that sets
# each. Only names that cannot be ordinary words of a message are listed.
OPTIONS = {
    "basin": {"t_max": "--t-max", "t1": "--t1", "kick_velocity": "--kick-velocity",
              "kick_omega": "--kick-omega", "out_dir": "--out", "chunk_size": "--chunk-size",
              "lanes": "--lanes", "contact_stiffness": "--contact-stiffness",
              "num_modules": "--modules", "rtol": "--rtol", "atol": "--atol"},
    "run": {"t_max": "--t-max", "max_steps": "--max-steps", "rtol": "--rtol", "atol": "--atol"},
    "response": {"measure_cycles": "--measure-cycles", "payload_mass": "--payload-mass",
                 "rtol": "--rtol", "atol": "--atol"},
    "compress": {"contact_stiffness": "--contact-stiffness"},
}
# Per command: the arguments that take a choice, which messages quote with their value
# (``model='axial'``, ``state 'B'``): rewritten with the value (``--model axial``).
CHOICES = {
    "basin": {"model": "--model", "param": "--param", "solver": "--solver", "pool": "--pool",
              "partition": "--partition"},
    "run": {"model": "--model", "solver": "--solver", "precision": "--precision"},
    "response": {"state": "--state", "direction": "--direction", "sweep": "--sweep",
                 "solver": "--solver"},
    "compress": {"twist": "--twist"},
}
# Not part of a name on either side: a letter, digit, underscore, hyphen, dot, quote or slash
# (a name inside a file path stays as it is).
_BEFORE, _AFTER = r"(?<![\w\-.'/])", r"(?![\w'/])"


def in_option_words(command: str, message: str) -> str:
    """`message` with the Python argument names of `command`'s `OPTIONS`, bare or as fields of
    an option group (``Integrator.t_max``), replaced by their options, and its `CHOICES`
    quoted with a value (``model='axial'``, ``model 'axial'``) by the option and the value
    (``--model axial``). A command without a table, or a message
    without such a name, is returned as it is."""
    for name, option in CHOICES.get(command, {}).items():
        message = re.sub(rf"{_BEFORE}{name}(?:=| )'([^']*)'", rf"{option} \1", message)
    for name, option in OPTIONS.get(command, {}).items():
        # also as a field of an option group (``Integrator.t_max``)
        message = re.sub(rf"{_BEFORE}(?:[A-Z]\w*\.)?{name}{_AFTER}", option, message)
    return message
