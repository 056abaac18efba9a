"""Regressors built once: each open-chain route stored on disk, keyed by what it is built from.

Building a regressor route costs from a tenth of a second (the per-body lumping) to minutes
(the symbolic route of a deep or turned tree), and it depends only on the robot: its
kinematic tree, its inertias (through the parameters' scales) and the route. So the result
is kept in a user cache folder, ``DRAKE_RBFN_CACHE`` or else ``$XDG_CACHE_HOME/drake_rbfn``
(``~/.cache/drake_rbfn``), one ``.npz`` file per entry, named by the SHA-256 of

* :data:`FORMAT` and the source text of :mod:`~drake_rbfn.mechanisms.regressor` (a change of
  the route's code is a new key: an old entry is never read as a new one),
* the route (``symbolic`` or ``per_body``),
* the plant's fingerprint (:func:`plant_fingerprint`: every joint's type, name, frames and
  axes, every body's name and spatial inertia, gravity).

Nothing stale is ever used: an entry is read only after its stored key matches, and is then
checked against the plant itself (:func:`check_entry`: its regressor times its parameters
reproduces MultibodyPlant's generalized forces at random states). An unreadable, mismatched
or failing entry is rebuilt, with one line saying so, and overwritten.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex, JointIndex

FORMAT = 1
CACHE_ENVIRONMENT = "DRAKE_RBFN_CACHE"
CHECK_TOLERANCE = 1e-9
"""Largest ``|Y theta - (M a + C u - tau_g)|`` of a cache entry at random states, relative to
the largest generalized force there (round-off is ~1e-14)."""


def cache_dir() -> Path:
    """The cache folder (module docstring); made on first write."""
    root = os.environ.get(CACHE_ENVIRONMENT)
    if root:
        return Path(root)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "drake_rbfn"


def _pose_values(transform) -> list[float]:
    return [*transform.rotation().matrix().ravel(), *transform.translation()]


def plant_fingerprint(plant: MultibodyPlant) -> str:
    """A text that changes with anything the regressor depends on: joints (type, name,
    parent, child, the frames' poses, axes), bodies (name, spatial inertia) and gravity,
    numbers to 17 significant digits."""
    items = []
    for k in range(plant.num_joints()):
        joint = plant.get_joint(JointIndex(k))
        entry = [joint.type_name(), joint.name(), joint.parent_body().name(),
                 joint.child_body().name(), joint.position_start(), joint.velocity_start(),
                 _pose_values(joint.frame_on_parent().GetFixedPoseInBodyFrame()),
                 _pose_values(joint.frame_on_child().GetFixedPoseInBodyFrame())]
        for axis in ("revolute_axis", "translation_axis"):
            if hasattr(joint, axis):
                entry.append(list(getattr(joint, axis)()))
        if joint.type_name() == "weld":
            entry.append(_pose_values(joint.X_FM()))
        items.append(entry)
    context = plant.CreateDefaultContext()
    world = plant.world_body().index()
    for k in range(plant.num_bodies()):
        if k == world:
            continue
        body = plant.get_body(BodyIndex(k))
        M = body.CalcSpatialInertiaInBodyFrame(context)
        items.append([body.name(), M.get_mass(), list(M.get_com()),
                      list(M.get_unit_inertia().get_moments()),
                      list(M.get_unit_inertia().get_products())])
    items.append(list(plant.gravity_field().gravity_vector()))
    return json.dumps(items, default=lambda x: float(x))


def entry_key(plant: MultibodyPlant, method: str, code: str) -> str:
    """The SHA-256 (hex) that names a route's entry (module docstring); ``code`` is the text
    of the module that builds the routes."""
    digest = hashlib.sha256()
    for part in (str(FORMAT), code, method, plant_fingerprint(plant)):
        digest.update(part.encode())
        digest.update(b"\0")
    return digest.hexdigest()


def _path(key: str) -> Path:
    return cache_dir() / f"regressor-{key[:32]}.npz"


def store(key: str, method: str, data: dict, log: Callable[[str], None]) -> None:
    """Write an entry (atomically: a temporary file renamed), or say in one line why not."""
    path = _path(key)
    texts = ("parameter_names", "source", "theta_source")
    arrays = {k: np.asarray(v) for k, v in data.items() if k not in texts}
    meta = {"format": FORMAT, "key": key, "method": method,
            **{k: data[k] for k in texts if k in data}}
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp.npz")
        np.savez(tmp, meta=np.array(json.dumps(meta)), **arrays)
        os.replace(tmp, path)
    except OSError as error:
        log(f"regressor cache: not written ({error}); the route is rebuilt next time")


def load(key: str, method: str, log: Callable[[str], None]) -> dict | None:
    """The entry's data if ``key``'s file exists and holds that key and route; None if there
    is none. An unreadable or mismatched file is reported in one line and ignored."""
    path = _path(key)
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as npz:
            meta = json.loads(str(npz["meta"]))
            data = {k: npz[k] for k in npz.files if k != "meta"}
    except Exception as error:  # noqa: BLE001 (any unreadable file: rebuilt, never used)
        log(f"regressor cache entry {path.name} is unreadable ({type(error).__name__}); "
            "rebuilt")
        return None
    if meta.get("format") != FORMAT or meta.get("key") != key or meta.get("method") != method:
        log(f"regressor cache entry {path.name} is for another robot or version; rebuilt")
        return None
    for k in ("parameter_names", "source", "theta_source"):
        if k in meta:
            data[k] = meta[k]
    return data


def check_entry(route, plant: MultibodyPlant, shape, *, seed: int = 7) -> float:
    """``max |Y_O theta - (M a + C(v) u - tau_g)|`` over the largest such force, at three
    random states of the robot's scales: a route rebuilt from an entry must reproduce the
    plant's own dynamics with the plant's own parameters."""
    context = plant.CreateDefaultContext()
    theta = route.theta_of(plant, context)
    rng = np.random.default_rng(seed)
    worst, scale = 0.0, 0.0
    for _ in range(3):
        q, v, a, u = shape.random_state(rng)
        plant.SetPositions(context, q)
        M = plant.CalcMassMatrix(context)

        def bias(w):
            plant.SetVelocities(context, w)
            return plant.CalcBiasTerm(context)

        forces = M @ a + 0.25 * (bias(v + u) - bias(v - u)) - (
            plant.CalcGravityGeneralizedForces(context))
        worst = max(worst, float(np.abs(route(q, v, a, u) @ theta - forces).max()))
        scale = max(scale, float(np.abs(forces).max()))
    return worst / scale if scale > 0 else worst
