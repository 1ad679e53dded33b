"""Gymnasium ids of dirl's environments, registered when `dirl` is imported.

One id per built-in track, derived from `dirl.BUILTIN_TRACKS` (`dirl-speedway` is
`dirl/Speedway-v0`, `dirl-technical` `dirl/Technical-v0`, `dirl-spirals` `dirl/Spirals-v0`), and
`dirl/Track-v0`, whose required `track=` is a built-in name, an installed TORCS track's name or a
TORCS track file. `gymnasium.make(id, **kwargs)` builds a `dirl.DirlEnv` (one car) and
`gymnasium.make_vec(id, num_envs=N, **kwargs)` the native batch `dirl.DirlVectorEnv` (through
the spec's `vector_entry_point`, not N copies); the keyword arguments go to `dirl._core.VecEnv`.

No `max_episode_steps` is registered: the core truncates an episode itself at its `max_steps`
(default 10,000 control steps of 20 ms), and gymnasium's `TimeLimit` would count `step` calls
instead (k control steps each with `action_repeat=k`) and set `truncated` on top of the core's
flags, a second limit that disagrees with the first. Pass `max_steps=` to change the limit.
`gymnasium.make(..., max_episode_steps=n)` still adds a `TimeLimit` if one is wanted.
"""
from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

import gymnasium as gym
from gymnasium.envs.registration import EnvSpec, VectorizeMode

from dirl import _core

if TYPE_CHECKING:
    from dirl.envs import DirlEnv, DirlVectorEnv

NAMESPACE = "dirl"
VERSION = 0
#: The id whose `track=` names any track (built-in, installed TORCS track or TORCS file).
GENERIC_ID = f"{NAMESPACE}/Track-v{VERSION}"
ENTRY_POINT = "dirl.envs:DirlEnv"
VECTOR_ENTRY_POINT = "dirl.envs:DirlVectorEnv"
GENERIC_ENTRY_POINT = "dirl.registration:make_track_env"
GENERIC_VECTOR_ENTRY_POINT = "dirl.registration:make_track_vector_env"


def track_id(name: str) -> str:
    """The gymnasium id of built-in track `name`: "dirl-speedway" -> "dirl/Speedway-v0"."""
    stem = name.removeprefix(f"{NAMESPACE}-")
    return f"{NAMESPACE}/{''.join(part.capitalize() for part in stem.split('-'))}-v{VERSION}"


#: Built-in track name -> its gymnasium id.
TRACK_IDS: dict[str, str] = {name: track_id(name) for name in _core.BUILTIN_TRACKS}


def _need_track(track: Any, tracks: Any = None) -> None:
    if track is None and tracks is None:
        raise TypeError(
            f"{GENERIC_ID} needs track=: a built-in track ({', '.join(_core.BUILTIN_TRACKS)}), "
            "the name of an installed TORCS track or a TORCS track file"
        )


def make_track_env(track: str | os.PathLike[str] | _core.Track | None = None, **kwargs: Any) -> DirlEnv:
    """Entry point of `dirl/Track-v0`: a `DirlEnv` on `track` (required)."""
    from dirl.envs import DirlEnv

    _need_track(track)
    return DirlEnv(track, **kwargs)


def make_track_vector_env(
    track: str | os.PathLike[str] | _core.Track | None = None, num_envs: int = 1, **kwargs: Any
) -> DirlVectorEnv:
    """Vector entry point of `dirl/Track-v0`: a `DirlVectorEnv` of `num_envs` cars on `track`,
    or on several with `tracks=[...]`."""
    from dirl.envs import DirlVectorEnv

    _need_track(track, kwargs.get("tracks"))
    return DirlVectorEnv(track, num_envs=num_envs, **kwargs)


# gymnasium.make reads an entry point's metadata to check `render_mode` (and to add its
# rendering wrappers); give the generic entry points DirlEnv's.
make_track_env.metadata = {"render_modes": ["rgb_array"], "render_fps": 50}  # type: ignore[attr-defined]


def _registered_specs() -> list[EnvSpec]:
    specs = [
        EnvSpec(id=tid, entry_point=ENTRY_POINT, vector_entry_point=VECTOR_ENTRY_POINT, kwargs={"track": name})
        for name, tid in TRACK_IDS.items()
    ]
    specs.append(EnvSpec(id=GENERIC_ID, entry_point=GENERIC_ENTRY_POINT, vector_entry_point=GENERIC_VECTOR_ENTRY_POINT))
    return specs


def register_envs() -> None:
    """Registers every dirl id with gymnasium. Idempotent: an id already registered with the
    same spec is left alone (no "Overriding environment" warning on a second call or a
    reload); one registered differently is replaced."""
    for spec in _registered_specs():
        old = gym.registry.get(spec.id)
        if old == spec:
            continue
        if old is not None:
            del gym.registry[spec.id]
        gym.register(
            id=spec.id,
            entry_point=spec.entry_point,
            vector_entry_point=spec.vector_entry_point,
            kwargs=dict(spec.kwargs),
        )


def track_arg(track: str | os.PathLike[str] | _core.Track) -> str:
    """`track` as a spec keeps it: a name or a path (a `dirl.Track` by its name if built in, else
    by the file it was loaded from), so that the spec can be copied and made again."""
    if isinstance(track, _core.Track):
        return track.source.removeprefix("builtin:") if track.source.startswith("builtin:") else track.source
    return os.fspath(track)


def spec_for(
    track: str | os.PathLike[str] | _core.Track | None, kwargs: dict[str, Any], num_envs: int | None = None
) -> EnvSpec:
    """The spec of an env built directly (`dirl.make`, `dirl.make_vec`, the classes) on `track`
    with `kwargs`: the built-in track's id, or `dirl/Track-v0` with `track=`. It equals the spec
    that `gymnasium.make` (`num_envs` None) or `gymnasium.make_vec` gives the same env, so
    `gymnasium.make(env.spec)` or `gymnasium.make_vec(env.spec)` builds it again."""
    if track is None:  # a multi-track batch: dirl/Track-v0 with tracks=[...]
        tid = GENERIC_ID
        spec_kwargs: dict[str, Any] = {**kwargs, "tracks": [track_arg(t) for t in kwargs["tracks"]]}
    else:
        name = track_arg(track)
        tid = TRACK_IDS.get(name, GENERIC_ID)
        spec_kwargs = {"track": name, **kwargs}
    generic = tid == GENERIC_ID
    if num_envs is None:
        # gymnasium.make's spec of the unwrapped env: no checker, no order enforcing.
        flags = {"order_enforce": False, "disable_env_checker": True}
    else:
        # gymnasium.make_vec's: the registered flags, the batch size and the mode in kwargs.
        flags = {}
        if num_envs != 1:
            spec_kwargs["num_envs"] = num_envs
        spec_kwargs["vectorization_mode"] = VectorizeMode.VECTOR_ENTRY_POINT.value
    return EnvSpec(
        id=tid,
        entry_point=GENERIC_ENTRY_POINT if generic else ENTRY_POINT,
        vector_entry_point=GENERIC_VECTOR_ENTRY_POINT if generic else VECTOR_ENTRY_POINT,
        kwargs=spec_kwargs,
        **flags,
    )
