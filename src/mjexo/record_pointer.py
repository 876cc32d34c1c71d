"""A record handed to a compiled plug-in by its address: one machine word instead of its fields.

numba passes a namedtuple of arrays to a compiled function as all of its fields' words (an array
is 7-9 words: its data, shape, strides, item size, ...): a controller's `ControllerInputs` is 44
words, written by the loop and read back by the plug-in at every call. `pointer_to(record)` keeps
the record in the calling function's frame (one slot, in its entry block) and gives its address,
typed `RecordPointer(record type)`; a plug-in compiled for that type reads `inputs.meas` exactly as
it would from the namedtuple (a field loaded from memory when it is read). Only reading fields by
name is supported (no indexing, no unpacking), which is how the plug-in protocol reads its inputs
(mjexo.plugins, mjexo.controllers.spec). The address is valid while the function that made it
runs: the loop makes it once per `run_chunk` and hands it to the plug-ins it calls.
"""

from __future__ import annotations

from numba import types
from numba.core import cgutils
from numba.core.imputils import impl_ret_borrowed
from numba.core.typing.templates import AttributeTemplate
from numba.extending import infer_getattr, intrinsic, lower_getattr_generic, models, register_model


class RecordPointer(types.Type):
    """The address of a record (a numba NamedTuple type) in memory; its fields read by name."""

    def __init__(self, record: types.NamedTuple):
        self.record = record
        super().__init__(name=f"RecordPointer({record})")

    @property
    def key(self):
        return self.record


@register_model(RecordPointer)
class _RecordPointerModel(models.PrimitiveModel):
    def __init__(self, dmm, fe_type):
        super().__init__(dmm, fe_type, dmm.lookup(fe_type.record).get_data_type().as_pointer())


@infer_getattr
class _RecordPointerAttributes(AttributeTemplate):
    key = RecordPointer

    def generic_resolve(self, typ, attr):
        fields = typ.record.fields
        return typ.record.types[fields.index(attr)] if attr in fields else None


@lower_getattr_generic(RecordPointer)
def _field(context, builder, typ, value, attr):
    index = typ.record.fields.index(attr)
    field_type = typ.record.types[index]
    data = builder.load(cgutils.gep_inbounds(builder, value, 0, index))
    return impl_ret_borrowed(context, builder, field_type, context.data_model_manager[field_type].from_data(builder, data))


@intrinsic
def pointer_to(typingctx, record):
    """The record stored in the calling function's frame, and its address (the module doc)."""
    if not isinstance(record, types.BaseNamedTuple):
        return None

    def codegen(context, builder, sig, args):
        model = context.data_model_manager[record]
        slot = cgutils.alloca_once(builder, model.get_data_type())
        builder.store(model.as_data(builder, args[0]), slot)
        return slot
    return RecordPointer(record)(record), codegen
