"""The base of every parameter group: frozen, unknown keys rejected, no inf or NaN.

A group is a pydantic model beside the algorithm it tunes (as ManiSkill keeps a controller's config
beside the controller); each field carries its unit in its description and the seed's value as its
default where the seed gives one (D4.1.1 and its attached papers), otherwise ours, saying why.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class ParamGroup(BaseModel):
    """A group of tunables: ``[params.<group>]`` in a world file."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
