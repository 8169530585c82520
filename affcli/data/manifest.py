"""The shape of a store's manifest (what readers rely on) and the self-description of its arrays.

The manifest's own version, ``schema_version``, is data/schema.py's; a store made from other stores
records where its rows came from in ``derivation`` (data/derive.py, docs/datasets.md).

Self-description (for tools that open the store with plain zarr). Only rows ``[0, committed)`` of
any array hold data, ``committed`` being the root attribute ``affcli.committed`` (the group
``rollouts`` says so in its ``description`` attribute). Every array has zarr v3 ``dimension_names``,
the first always ``"rollout"``::

    agent, action, object, outcome, seed   ("rollout",)
    duration                               ("rollout",)  (stores written before it lack it)
    effect                                 ("rollout", "time", "effect_dim")
    depth                                  ("rollout", "y", "x")
    joints/<agent>                         ("rollout", "time", "joint")
    commanded/<agent>, measured/<agent>    the same (the recording of the action joints/ does not hold)
    anything else (scenario extras)        ("rollout", "axis1", "axis2", ...)

and these attributes (schema ``affcli_schema`` = 1; keys not listed are absent)::

    affcli_schema  int        1, the version of this attribute schema
    description    str        what one row holds
    units          str        unit of every value: depth "m"; effect the manifest's effect.units
                              (e.g. "m", "N"); joints "mixed" (see column_units) or "rad"; codes
                              "code into manifest <table>"; duration "s"; absent where unknown
                              (seed, extras)
    code_table     str        codes only: the manifest key that the codes index ("agents": the
                              order of its keys; roll's direction extra: "directions")
    effect_name    str        effect only: the manifest's effect.name (e.g. "object_displacement")
    column_names   list[str]  joints only: one per column, the manifest's agents[a].joints
    column_units   list[str]  joints only: "rad" for each arm joint angle, "1" for the column named
                              gripper_closure (the last one in affcli: 0 open .. 1 commanded fully
                              closed; see sim/robots.py)
    agent          str        joints only: the agent whose rows these are
    agent_code     int        joints only: that agent's code in rollouts/agent
    padding        str        joints only: rows whose rollouts/agent != agent_code are zero padding
                              (another agent acted)

They are written once at create (array metadata is never rewritten) and are pure metadata: data,
chunking and codecs are unchanged, and so is the manifest (no effect on ``config_hash``). Stores
written before they existed have none and are read and validated exactly as before.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

# Version of the per-array attribute schema (module doc); absent on stores written before it.
ARRAY_SCHEMA = 1
# Row arrays whose values are codes into a manifest table.
ACTION_ARRAYS = ("joints", "commanded", "measured")  # joints/ = the manifest action_channel
CODE_TABLES = {"agent": "agents", "action": "actions", "object": "objects", "outcome": "outcomes"}
# Manifest tables that open() requires (the code arrays index them).
TABLE_KEYS = ("agents", "objects", "actions", "outcomes")

if TYPE_CHECKING:  # annotations only: the store imports this module
    from affcli.data.store import ArraySpec

MANIFEST_ATTR = "affcli"  # root attribute that holds the manifest


def code_table_sizes(m: dict[str, Any]) -> dict[str, int]:
    """Code array -> number of entries of the manifest table its codes index (a code must be below it)."""
    return {name: len(m.get(table) or ()) for name, table in CODE_TABLES.items()}


def is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def json_kind(value: Any) -> str:
    if isinstance(value, dict):
        return "object"
    if isinstance(value, list):
        return "list"
    if isinstance(value, str):
        return "string"
    if isinstance(value, bool) or value is None:
        return "literal"
    if isinstance(value, int | float):
        return "number"
    return type(value).__name__


def manifest_problems(m: dict[str, Any]) -> list[str]:
    """The manifest tables have the shapes that readers rely on (cheap: the manifest only).

    agents: {name: {"dof": int >= 1, ...}} (codes index its key order); objects: [{"name": str, ...}];
    actions, outcomes: [str]; effect (if present): {...}; tuple_by (if present): [str].
    """
    problems: list[str] = []
    for key in TABLE_KEYS:
        if key not in m:
            problems.append(f"manifest lacks {key!r}")
    agents = m.get("agents")
    if "agents" in m:
        if not isinstance(agents, dict):
            problems.append(
                f"manifest agents is a JSON {json_kind(agents)}, expected an object name -> {{dof, joints, ...}}"
            )
        else:
            arrays = m.get("arrays") if isinstance(m.get("arrays"), dict) else {}
            for name, entry in agents.items():
                if not isinstance(entry, dict) or not is_int(entry.get("dof")) or entry["dof"] < 1:
                    dof = entry.get("dof") if isinstance(entry, dict) else None
                    problems.append(f"manifest agents[{name!r}] has no positive integer dof (got {dof!r})")
                    continue
                spec = arrays.get(f"joints/{name}")
                shape = spec.get("shape") if isinstance(spec, dict) else None
                if isinstance(shape, list) and shape and shape[-1] != entry["dof"]:
                    problems.append(
                        f"manifest agents[{name!r}] has dof {entry['dof']}, array joints/{name} has {shape[-1]} columns"
                    )
    objects = m.get("objects")
    if "objects" in m:
        if not isinstance(objects, list):
            problems.append(f"manifest objects is a JSON {json_kind(objects)}, expected a list of {{name, ...}}")
        else:
            bad = [i for i, obj in enumerate(objects) if not isinstance(obj, dict) or not isinstance(obj.get("name"), str)]
            if bad:
                problems.append(f"manifest objects[{bad[0]}] is not an object with a string name")
    for key in ("actions", "outcomes"):
        table = m.get(key)
        if key in m and (not isinstance(table, list) or not all(isinstance(x, str) for x in table)):
            problems.append(f"manifest {key} is not a list of names")
    if "effect" in m and not isinstance(m["effect"], dict):
        problems.append(f"manifest effect is a JSON {json_kind(m['effect'])}, expected an object {{name, units, dim}}")
    elif "effect" in m and "dim" in m["effect"] and not (is_int(m["effect"]["dim"]) and m["effect"]["dim"] >= 1):
        problems.append(f"manifest effect dim is {m['effect']['dim']!r}, expected a positive integer")
    if "T" in m and not (is_int(m["T"]) and m["T"] >= 1):
        problems.append(f"manifest T is {m['T']!r}, expected a positive integer (time points per trajectory)")
    size = m.get("image_size")
    if "image_size" in m and not (isinstance(size, list) and len(size) == 2 and all(is_int(v) and v >= 1 for v in size)):
        problems.append(f"manifest image_size is {size!r}, expected [H, W] of positive integers")
    if "tuple_by" in m and (not isinstance(m["tuple_by"], list) or not all(isinstance(x, str) for x in m["tuple_by"])):
        problems.append("manifest tuple_by is not a list of key names")
    return problems


def array_metadata(name: str, spec: ArraySpec, manifest: dict[str, Any]) -> tuple[dict[str, Any], tuple[str, ...]]:
    """(attributes, dimension_names) of one array, per the schema in the module doc."""
    ndim = len(spec.shape)
    dims: tuple[str, ...] = ("rollout", *(f"axis{i}" for i in range(1, ndim + 1)))
    attrs: dict[str, Any] = {"affcli_schema": ARRAY_SCHEMA}
    agents = manifest.get("agents") if isinstance(manifest.get("agents"), dict) else {}
    tuple_by = manifest.get("tuple_by") if isinstance(manifest.get("tuple_by"), list) else []
    table = CODE_TABLES.get(name)
    if table is None and name in tuple_by and isinstance(manifest.get(f"{name}s"), list):
        table = f"{name}s"  # a scenario's task code, e.g. roll's direction -> manifest["directions"]
    if table is not None:
        if ndim == 0:
            dims = ("rollout",)
        order = " (the order of its keys)" if table == "agents" else ""
        attrs.update(
            description=f"per-rollout {name} code: index into the manifest table {table!r}{order}, "
            f"root attribute {MANIFEST_ATTR}.{table}",
            units=f"code into manifest {table}",
            code_table=table,
        )
    elif name == "seed" and ndim == 0:
        attrs["description"] = "per-rollout RNG seed (derived from the manifest seed and the row index)"
    elif name == "duration" and ndim == 0:
        dims = ("rollout",)
        attrs.update(description="the rollout's real length: every trajectory's samples are evenly spread over "
                     "these seconds (normalised time t in [0, 1] is t * duration seconds from its start)", units="s")
    elif name == "effect" and ndim == 2:
        dims = ("rollout", "time", "effect_dim")
        info = manifest.get("effect") if isinstance(manifest.get("effect"), dict) else {}
        effect_name = info.get("name") if isinstance(info.get("name"), str) else "effect"
        attrs["description"] = (
            f"effect trajectory {effect_name!r}: {spec.shape[0]} samples evenly spread over each rollout "
            f"(normalised time 0..1), {spec.shape[1]} components"
        )
        attrs["effect_name"] = effect_name
        if isinstance(info.get("units"), str):
            attrs["units"] = info["units"]
    elif name == "depth" and ndim == 2:
        dims = ("rollout", "y", "x")
        attrs.update(
            description="depth image of the scene before the action, metres along the camera's optical axis "
            "(rendered without the robot)",
            units="m",
        )
    elif name.split("/")[0] in ACTION_ARRAYS and name.count("/") == 1 and ndim == 2:
        dims = ("rollout", "time", "joint")
        group, agent = name.split("/")
        # joints/ holds the manifest's action_channel (stores before it: measured); the other is named by itself
        recording = manifest.get("action_channel", "measured") if group == "joints" else group
        what = ("commanded joint targets (rad) given to the arm's position controller" if recording == "commanded"
                else "measured arm joint angles (rad)")
        dof = spec.shape[1]
        entry = agents.get(agent) if isinstance(agents.get(agent), dict) else {}
        names = entry.get("joints")
        if not (isinstance(names, list) and len(names) == dof and all(isinstance(n, str) for n in names)):
            # affcli's convention (sim/robots.py): arm joints, then the gripper closure
            names = [*(f"joint{i}" for i in range(dof - 1)), "gripper_closure"][:dof]
        # every affcli arm joint is revolute (rad); the closure is a fraction (0 open .. 1 closed)
        units = ["1" if n == "gripper_closure" else "rad" for n in names]
        closure = ((" and the closure command" if recording == "commanded" else " and the measured gripper closure")
                   + " (0 open .. 1 commanded fully closed)") if "1" in units else ""
        attrs.update(
            description=(
                f"action trajectory of {agent}: {spec.shape[0]} samples evenly spread over each rollout "
                f"(normalised time 0..1) of the {what}{closure}, one column each "
                f"(see column_names)"
            ),
            units="mixed" if len(set(units)) > 1 else units[0] if units else "rad",
            column_names=list(names),
            column_units=units,
            agent=agent,
        )
        if agent in agents:
            code = list(agents).index(agent)
            attrs.update(
                agent_code=code,
                padding=f"rows whose rollouts/agent != {code} are zero padding (another agent acted)",
            )
    else:
        scenario = manifest.get("scenario")
        attrs["description"] = f"scenario-specific per-rollout array {name!r} (scenario {scenario!r})"
    return attrs, dims
