"""`OpenModel`: a typed open object, the base of every response schema whose body is a stored dict
(a worker's progress report, an engine's result summary, the analytic values).

Those dicts were written by another process, possibly by an older release, and are answered as they
were written; the schema is there to document and type them for a client generator (units in the
field descriptions), not to reshape them.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any

from pydantic import (
    BaseModel,
    ConfigDict,
    PrivateAttr,
    SerializerFunctionWrapHandler,
    ValidationError,
    ValidatorFunctionWrapHandler,
    model_serializer,
    model_validator,
)

log = logging.getLogger(__name__)


class OpenModel(BaseModel):
    """A typed open object: the listed keys are typed (and documented, with units, for a generated
    client), any other key passes through. Dumped, it is exactly the mapping it was made from, at any
    depth: no absent key added as null, no number retyped (2.0 stays 2.0, 2 stays 2), whatever the
    route's options. A value of another type than listed (an older writer's) is kept as written, with
    a warning in the log: the stored dict is the writer's, never the client's input, so one odd value
    must not cost the response."""

    model_config = ConfigDict(extra="allow")

    _given: dict[str, Any] | None = PrivateAttr(None)

    @model_validator(mode="wrap")
    @classmethod
    def _keep_as_given(cls, data: Any, handler: ValidatorFunctionWrapHandler) -> OpenModel:
        try:
            model = handler(data)
        except ValidationError as exc:
            if not isinstance(data, Mapping):
                raise
            log.warning("%s with unexpected values kept as written: %s", cls.__name__,
                        "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors()))
            model = cls.model_construct(**data)
        if isinstance(data, Mapping):
            model._given = dict(data)
        return model

    @model_serializer(mode="wrap")
    def _as_given(self, handler: SerializerFunctionWrapHandler):  # noqa: ANN202 (the schema stays the model's)
        if self._given is not None:
            return self._given
        out = handler(self)
        return {k: v for k, v in out.items() if k not in type(self).model_fields or k in self.model_fields_set}
